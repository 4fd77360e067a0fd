"""The README's picture: one HUD frame of the bundled DQN driving ``highway3/dense``.

Drives one episode of the bundled ``dqn`` agent with ``render_mode="rgb_array"``
and saves the frame of a chosen decision (by default the first decision, past
the first ``--after-s`` seconds, at which the ego is mid-way through a lane
change, so the picture shows traffic, lane markings, the ego and the HUD at work).
Regenerate it with:

    .venv/bin/python scripts/make_readme_figure.py --out docs/images/hud_frame.png

The same seed gives the same frame (SUMO's ``--seed`` and the env's generator
both come from it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio

import lanesim  # noqa: F401  (registers the envs)
from lanesim.agents.registry import agent_overrides, ego_driver_for, make_agent
from lanesim.env import LanesimEnv
from lanesim.env.episode import decisions


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", default="highway3/dense", help="bundled name or .toml")
    p.add_argument("--agent", default="dqn", help="who drives the ego")
    p.add_argument("--seed", type=int, default=3, help="episode seed")
    p.add_argument("--after-s", type=float, default=20.0,
                   help="simulated seconds to let pass before looking for a lane change")
    p.add_argument("--frames-into-change", type=int, default=2,
                   help="decisions after the lane change starts (mid-way: 2 of its 4)")
    p.add_argument("--out", type=Path, default=Path("docs/images/hud_frame.png"),
                   help="PNG to write")
    return p.parse_args(args)


def main(options: argparse.Namespace) -> Path:
    """Drive until a lane change is under way after ``after_s``; save that frame."""
    env = LanesimEnv(options.scenario, render_mode="rgb_array",
                     ego_driver=ego_driver_for(options.agent),
                     overrides=agent_overrides(options.agent))
    frame = None
    try:
        policy = make_agent(options.agent, env.observation_space)
        start_s, change_at = None, None
        for i, info in enumerate(decisions(env, policy, options.seed, episode=0)):
            frame = env.render()
            start_s = info["time_s"] if start_s is None else start_s
            if (change_at is None and info.get("lane_change_started")
                    and info["time_s"] - start_s >= options.after_s):
                change_at = i
            if change_at is not None and i == change_at + options.frames_into_change:
                break
    finally:
        env.close()
    # With no lane change in the episode, its last frame is saved: it still shows the HUD.
    options.out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(options.out, frame)
    print(f"wrote {options.out} ({frame.shape[1]}x{frame.shape[0]} px)")
    return options.out


if __name__ == "__main__":
    main(get_options())
