"""Drive one episode of ``lanesim/Highway-v0`` with a hand-written policy; print its KPI row.

What it shows: ``gymnasium.make`` on a lanesim env, the ``Dict`` observation
(the 360-ray ``sensor`` stack, newest frame last), ``info["action_mask"]``, and the
episode's KPI row in ``info["kpi"]`` on the step that ends it. With ``--frames DIR``
it also saves every ``--every``-th rendered frame (bird's-eye view + HUD) as PNG.
Run:

    .venv/bin/python examples/drive_episode.py
    .venv/bin/python examples/drive_episode.py --episode-s 30 --frames runs/frames

The policy: speed up; when something is less than ``--gap-m`` ahead, change to
the left lane if it is free; otherwise drift back right when the right side is
clear (keep right). SUMO's safety checks stay on (``ego.safety = "sumo"``), so an
unsafe request is refused rather than crashing.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import gymnasium as gym
import imageio.v3 as iio
import numpy as np

import lanesim  # noqa: F401  (registers lanesim/Highway-v0 and friends)
from lanesim.env import Action

#: KPI columns printed (the row has more: reward terms, seeds, versions, ...).
SHOWN = ["avg_speed_kmh", "distance_m", "overtakes", "overtaken_by", "lane_changes",
         "collisions", "min_ttc_s", "reason", "return"]


def choose(sensor: np.ndarray, mask: np.ndarray, range_m: float, gap_m: float) -> int:
    """One decision from the newest sensor frame (ray i: i degrees clockwise of heading).

    Readings are distance ÷ range, 1 = nothing within range."""
    distance_m = sensor * range_m
    ahead_m = distance_m[np.r_[355:360, 0:6]].min()       # a narrow cone straight ahead
    left_m = distance_m[235:305].min()                   # beside, to the left
    right_m = distance_m[55:125].min()                   # beside, to the right
    right_ahead_m = distance_m[20:55].min()              # ahead in the lane to the right
    if ahead_m < gap_m and mask[Action.LANE_LEFT] and left_m > 4.0:
        return int(Action.LANE_LEFT)
    if mask[Action.LANE_RIGHT] and right_m > 4.0 and right_ahead_m > 2 * gap_m:
        return int(Action.LANE_RIGHT)
    return int(Action.FASTER if mask[Action.FASTER] else Action.IDLE)


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--env-id", default="lanesim/Highway-v0", help="a registered lanesim env")
    p.add_argument("--seed", type=int, default=0, help="reset seed (SUMO's --seed)")
    p.add_argument("--episode-s", type=float, default=60.0, help="episode duration (s)")
    p.add_argument("--gap-m", type=float, default=30.0,
                   help="change lanes when the vehicle ahead is closer than this")
    p.add_argument("--frames", type=Path, help="folder for PNG frames (none if not given)")
    p.add_argument("--every", type=int, default=20, help="save the frame of every N-th decision")
    return p.parse_args(args)


def main(options: argparse.Namespace) -> dict:
    """Drive the episode; return its KPI row (and save frames when asked)."""
    env = gym.make(options.env_id, render_mode="rgb_array" if options.frames else None,
                   overrides={"episode": {"duration_s": options.episode_s}})
    range_m = env.unwrapped.scenario.observation.sensor_range_m
    saved = []
    try:
        obs, info = env.reset(seed=options.seed)
        for decision in itertools.count(1):
            action = choose(obs["sensor"][-1], info["action_mask"], range_m, options.gap_m)
            obs, reward, terminated, truncated, info = env.step(action)
            if options.frames and decision % options.every == 0:
                options.frames.mkdir(parents=True, exist_ok=True)
                path = options.frames / f"decision_{decision:04d}.png"
                iio.imwrite(path, env.render())
                saved.append(path)
            if terminated or truncated:
                break
    finally:
        env.close()
    kpi = info["kpi"]
    for column in SHOWN:
        value = kpi[column]
        print(f"{column:>14}  {value:.2f}" if isinstance(value, float) else
              f"{column:>14}  {value}")
    if saved:
        print(f"{len(saved)} frames in {options.frames}")
    return kpi


if __name__ == "__main__":
    main(get_options())
