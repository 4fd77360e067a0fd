"""``lanesim eval``: evaluate an agent (e.g. ``dqn:CHECKPOINT``) on a scenario.

The same as ``lanesim run`` with the agent first; for a DQN checkpoint the env's
observation parts are set to those the model was trained with.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lanesim.agents.registry import agent_forms
from lanesim.cli import run
from lanesim.cli.common import positive_int, seed_number


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate an agent on a scenario", description=__doc__)
    p.add_argument("scenario", nargs="?", default="highway3/dense",
                   help="bundled name or a scenario .toml (default: highway3/dense)")
    p.add_argument("--agent", default="dqn", help=f"one of {agent_forms()} (dqn alone: the "
                   "bundled model)")
    p.add_argument("--episodes", type=positive_int, default=5, help="episodes to drive")
    p.add_argument("--seed", type=seed_number, default=100,
                   help="first seed (held out from training's seeds)")
    p.add_argument("--out", type=Path, default=Path("runs/eval"),
                   help="folder for episodes.csv and videos")
    p.add_argument("--video", action="store_true", help="write the first episode as MP4")
    p.add_argument("--video-fps", type=positive_int, default=8,
                   help="frames per second of the video")
    p.add_argument("--safety", choices=("sumo", "none"), help="override ego.safety")
    p.set_defaults(func=main, backend=None, gui=False)


def main(options: argparse.Namespace) -> int:
    return run.main(options)
