"""How a driver uses its actions and lanes: the share of each action it asks for, the
share of decisions spent in each lane, and its mean speed and target speed, over a few
full episodes of ``lanesim/Highway-v0`` (``highway3/dense``). Example::

    .venv/bin/python studies/lane_habits.py dqn:runs/ablation/base/seed7/checkpoint.pt \\
        dqn:runs/ablation/base/seed8/checkpoint.pt --seeds 200 201 202 203

Batch seed *s* runs SUMO seed 1000·*s*, as ``lanesim batch`` does (seeds 200–399 are
the ablation's held-out seeds). Lane 0 is the rightmost.
"""

from __future__ import annotations

import argparse
import collections

import gymnasium as gym
import numpy as np

import lanesim  # noqa: F401  (registers the env)
from lanesim.agents.registry import make_agent
from lanesim.env.actions import Action


def habits(spec: str, seeds: list[int]) -> str:
    env = gym.make("lanesim/Highway-v0")
    try:
        agent = make_agent(spec, env.observation_space)
        actions: collections.Counter = collections.Counter()
        lanes: collections.Counter = collections.Counter()
        speeds, targets = [], []
        for seed in seeds:
            obs, info = env.reset(seed=seed * 1000)
            agent.reset(seed)
            done = False
            while not done:
                action = int(agent.act(obs, info))
                actions[Action(action).name] += 1
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                speeds.append(info["speed_mps"] * 3.6)
                targets.append(info["target_speed_mps"] * 3.6)
                lanes[info["lane_index"]] += 1
    finally:
        env.close()
    n = sum(actions.values())
    asked = ", ".join(f"{a.name} {actions[a.name] / n:.0%}" for a in Action)
    where = ", ".join(f"{k}: {v / n:.0%}" for k, v in sorted(lanes.items()))
    return (f"{spec}: {np.mean(speeds):.1f} km/h (target {np.mean(targets):.1f}); "
            f"asks {asked}; lanes {where}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("agents", nargs="+", help="agent specs, as lanesim batch takes them")
    parser.add_argument("--seeds", nargs="+", type=int, default=[200, 201, 202, 203])
    args = parser.parse_args()
    for spec in args.agents:
        print(habits(spec, args.seeds), flush=True)


if __name__ == "__main__":
    main()
