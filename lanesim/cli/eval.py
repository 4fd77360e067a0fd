"""``lanesim eval``: evaluate an agent (e.g. ``dqn:CHECKPOINT``) on a scenario.

The same as ``lanesim run`` with the agent first; for a DQN checkpoint the env's
observation parts are set to those the model was trained with.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lanesim.cli import run
from lanesim.cli.common import non_negative_int, positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate an agent on a scenario", description=__doc__)
    p.add_argument("scenario", nargs="?", default="highway3/dense")
    p.add_argument("--agent", default="dqn", help="dqn (bundled), dqn:CHECKPOINT, sumo, ...")
    p.add_argument("--episodes", type=positive_int, default=5)
    p.add_argument("--seed", type=non_negative_int, default=100)
    p.add_argument("--out", type=Path, default=Path("runs/eval"))
    p.add_argument("--video", action="store_true")
    p.add_argument("--video-fps", type=positive_int, default=8)
    p.add_argument("--safety", choices=("sumo", "none"))
    p.set_defaults(func=main, backend=None, gui=False)


def main(options: argparse.Namespace) -> int:
    return run.main(options)
