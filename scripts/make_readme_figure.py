"""The README's picture: one HUD frame of the bundled DQN driving ``highway3/dense``.

Drives the bundled ``dqn`` agent (it observes the ray sensor and the ego vector,
not the image, so the picture's size and zoom change nothing it sees) with
``render_mode="rgb_array"`` and saves the frame taken ``--frames-into-change``
decisions after the first lane change that starts past ``--after-s`` seconds:
traffic, lane markings, the ego (red) turning into the next lane, and the HUD.
Regenerate it with:

    .venv/bin/python scripts/make_readme_figure.py --out docs/images/hud_frame.png

The same options give the same frame (the seed is SUMO's ``--seed`` and the env's
generator). If no lane change starts, the episode's last frame is saved.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio

from lanesim.agents.registry import agent_overrides, ego_driver_for, make_agent
from lanesim.env import LanesimEnv
from lanesim.env.episode import decisions


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", default="highway3/dense", help="bundled name or .toml")
    p.add_argument("--agent", default="dqn", help="who drives the ego (an agent spec)")
    p.add_argument("--seed", type=int, default=16, help="episode seed")
    p.add_argument("--after-s", type=float, default=15.0,
                   help="simulated seconds after the ego entered before a lane change counts")
    p.add_argument("--frames-into-change", type=int, default=1,
                   help="decisions after the lane change started")
    p.add_argument("--size-px", type=int, default=480, help="frame side (render_size_px)")
    p.add_argument("--metres-per-pixel", type=float, default=0.15,
                   help="zoom: 480 px x 0.15 m = 72 m of road")
    p.add_argument("--out", type=Path, default=Path("docs/images/hud_frame.png"),
                   help="PNG to write")
    return p.parse_args(args)


def main(options: argparse.Namespace) -> Path:
    overrides = agent_overrides(options.agent)
    overrides.setdefault("observation", {}).update(
        render_size_px=options.size_px, metres_per_pixel=options.metres_per_pixel)
    env = LanesimEnv(options.scenario, render_mode="rgb_array",
                     ego_driver=ego_driver_for(options.agent), overrides=overrides)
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
    options.out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(options.out, frame)
    print(f"wrote {options.out} ({frame.shape[1]}x{frame.shape[0]} px, decision {i})")
    return options.out


if __name__ == "__main__":
    main(get_options())
