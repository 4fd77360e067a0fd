"""The seed study: image-only vs sensor-only vs both, for the same step budget.

Trains one DQN per input kind on highway3/dense (safety `sumo`, compact
network, the same seed and hyperparameters as the bundled model except the
budget), then evaluates each greedily on held-out seeds and prints mean speed
(with a 95 % t-interval), lane changes per km and collisions. Runs go to
``runs/seed_study/<obs>``. Run:
``.venv/bin/python tools/seed_study.py [--steps 50000] [--episodes 12]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
from pathlib import Path

from agents.checkpoint import load_policy
from agents.dqn import scenario_overrides, train
from lanesim.env import HighwayEnv
from lanesim.runner import run_episode
from tools.train_bundled import CONFIG

#: two-sided 95 % Student t quantiles for n − 1 degrees of freedom (n ≤ 31)
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
       2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
       2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--first-seed", type=int, default=100, help="held-out seeds start here")
    parser.add_argument("--out", type=Path, default=Path("runs/seed_study"))
    parser.add_argument("--eval-only", action="store_true")
    args = parser.parse_args()
    results = []
    for obs in ("image", "sensor", "both"):
        cfg = dataclasses.replace(CONFIG, obs=obs, total_steps=args.steps, test_episodes=0)
        folder = args.out / obs
        if not args.eval_only:
            train(cfg, folder, quiet=True, log=lambda *_: None)
        env = HighwayEnv(cfg.scenario, overrides=scenario_overrides(cfg))
        try:
            policy = load_policy(str(folder / "checkpoint.pt"), env.observation_space)
            rows = [run_episode(env, policy, args.first_seed + k, 0)
                    for k in range(args.episodes)]
        finally:
            env.close()
        speeds = [r["avg_speed_kmh"] for r in rows]
        half = T95[len(speeds) - 2] * statistics.stdev(speeds) / math.sqrt(len(speeds))
        results.append((obs, statistics.mean(speeds), half,
                        statistics.mean(r["lane_changes_per_km"] for r in rows),
                        sum(r["collisions"] for r in rows)))
    print(f"highway3/dense, {args.steps} training steps each, {args.episodes} held-out "
          f"episodes (seeds {args.first_seed}..{args.first_seed + args.episodes - 1})")
    print(f"{'input':7s} {'mean km/h':>10s} {'95 % CI':>9s} {'LC/km':>6s} {'collisions':>10s}")
    for obs, mean, half, lc, coll in results:
        print(f"{obs:7s} {mean:10.1f} {'±' + format(half, '.1f'):>9s} {lc:6.2f} {coll:10d}")


if __name__ == "__main__":
    main()
