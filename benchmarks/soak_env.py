"""Memory soak: many consecutive episodes in one process, RSS measured as it goes.

Runs ``--episodes`` short episodes of ``highway3/dense`` (image + sensor on, a
``random`` policy) in one ``LanesimEnv`` — each reset reloads SUMO with
``libsumo.load`` — and prints RSS after the first episode and every
``--every`` episodes, then the growth. Run:
``.venv/bin/python benchmarks/soak_env.py --episodes 200``.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

from lanesim.agents.baselines import RandomPolicy
from lanesim.env import LanesimEnv
from lanesim.env.episode import run_episode


def rss_mb() -> float:
    # Current resident set (not the peak): read from /proc on Linux.
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--every", type=int, default=25)
    parser.add_argument("--duration-s", type=float, default=20.0)
    parser.add_argument("--warmup-s", type=float, default=30.0)
    args = parser.parse_args()
    env = LanesimEnv("highway3/dense", overrides={
        "episode": {"duration_s": args.duration_s}, "traffic": {"warmup_s": args.warmup_s}})
    policy = RandomPolicy()
    t0 = time.perf_counter()
    print(f"{'episode':>7s} {'RSS MB':>8s} {'elapsed s':>9s}")
    try:
        for episode in range(args.episodes):
            run_episode(env, policy, 0, episode)
            if episode == 0:
                first = rss_mb()
            if episode == 0 or (episode + 1) % args.every == 0:
                print(f"{episode + 1:7d} {rss_mb():8.1f} {time.perf_counter() - t0:9.1f}")
    finally:
        env.close()
    print(f"RSS growth from episode 1 to {args.episodes}: {rss_mb() - first:+.1f} MB "
          f"({args.duration_s:g} s episodes after a {args.warmup_s:g} s warm-up)")


if __name__ == "__main__":
    main()
