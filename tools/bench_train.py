"""DQN training throughput: env steps/s and gradient updates/s per input kind.

For image, sensor and both inputs, with 1 and 2 parallel envs, trains for
``--steps`` environment steps after a short observing phase on
``highway3/dense`` and prints the measured env steps per second (end to end,
updates included) and updates per second, plus replay bytes per transition.
Run: ``.venv/bin/python tools/bench_train.py [--steps 3000]``.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
from pathlib import Path

import pandas as pd

from agents.dqn import DQNConfig, ReplayMemory, scenario_overrides, space_signature, train
from lanesim.env import HighwayEnv


def replay_bytes(obs: str) -> float:
    cfg = DQNConfig(obs=obs)
    env = HighwayEnv(cfg.scenario, overrides=scenario_overrides(cfg))
    try:
        signature = space_signature(env.observation_space)
    finally:
        env.close()
    return ReplayMemory(1000, signature).bytes_per_transition()


def measure(obs: str, num_envs: int, steps: int, arch: str) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = DQNConfig(obs=obs, arch=arch, num_envs=num_envs, total_steps=steps + 500,
                        learning_starts=500, buffer_size=20_000, test_episodes=0,
                        checkpoint_every=10**9, seed=1)
        train(cfg, Path(tmp), quiet=True, log=lambda *_: None)
        log = pd.read_csv(Path(tmp) / "training.csv")
    last = log.iloc[-1]  # rates since the start of the run (observing included)
    return float(last["steps_per_s"]), float(last["updates_per_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--arch", default="compact", choices=("compact", "seed"))
    args = parser.parse_args()
    print(f"highway3/dense, {args.arch} network, {args.steps} training steps after 500 "
          f"observing, rates over the whole run; {platform.machine()}, {platform.python_version()}")
    print(f"{'input':7s} {'envs':>4s} {'env steps/s':>12s} {'updates/s':>10s} "
          f"{'replay B/transition':>20s}")
    for obs in ("image", "sensor", "both"):
        size = replay_bytes(obs)
        for num_envs in (1, 2):
            sps, ups = measure(obs, num_envs, args.steps, args.arch)
            print(f"{obs:7s} {num_envs:4d} {sps:12.0f} {ups:10.1f} {size:20.0f}")


if __name__ == "__main__":
    main()
