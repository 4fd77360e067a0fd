"""Distributed (Ape-X on Ray) vs single-process DQN training on highway3/dense.

Part 1, collection: env steps per second gathered with 1 and 2 actors on a local
Ray (the sum over actors, from the training log), and the learner's updates/s.
Part 2, learning: the same step budget trained single-process and with 2 actors;
for each, the wall time and env steps at which the rolling mean speed of the last
20 training episodes first reaches ``--threshold-kmh``, the final model's
greedy mean speed on held-out seeds, and both learning curves in one PNG. Run:
``.venv/bin/python benchmarks/bench_distributed.py [--collect-steps 3000] [--budget 40000]``.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import pandas as pd

from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.distributed import DistributedConfig, train_distributed
from lanesim.agents.dqn.envs import scenario_overrides
from lanesim.agents.dqn.policy import load_policy
from lanesim.agents.dqn.train import train
from lanesim.env import LanesimEnv
from lanesim.env.episode import run_episode


def config(steps: int, **changes) -> DQNConfig:
    base = dict(scenario="highway3/dense", obs="sensor", total_steps=steps,
                learning_starts=2_000, test_episodes=0, checkpoint_every=10**9, seed=5)
    base.update(changes)
    return DQNConfig(**base)


def held_out_speed(folder: Path, episodes: int) -> float:
    """Greedy mean speed of the run's final checkpoint on seeds 100, 101, ..."""
    cfg = config(1)
    env = LanesimEnv(cfg.scenario, overrides=scenario_overrides(cfg))
    try:
        policy = load_policy(str(folder / "checkpoint.pt"), env.observation_space)
        speeds = [run_episode(env, policy, 100 + k, 0)["avg_speed_kmh"] for k in range(episodes)]
    finally:
        env.close()
    return sum(speeds) / len(speeds)


def run(kind: str, steps: int, folder: Path, actors: int = 2) -> tuple[pd.DataFrame, float]:
    t0 = time.perf_counter()
    if kind == "single":
        train(config(steps), folder, quiet=True, log=lambda *_: None)
    else:
        train_distributed(config(steps), DistributedConfig(actors=actors), folder, quiet=True,
                          log=lambda *_: None)
    wall = time.perf_counter() - t0
    log = pd.read_csv(folder / "training.csv")
    log = log[log["phase"] == "train"].copy()
    # Wall time of each row, assuming the overall rate held (rates are logged per row).
    log["wall_s"] = log["step"] / log["steps_per_s"].clip(lower=1e-9)
    return log, wall


def first_reach(log: pd.DataFrame, threshold: float) -> tuple[float, float]:
    rolling = log["avg_speed_kmh"].rolling(20, min_periods=20).mean()
    hit = log[rolling >= threshold]
    if hit.empty:
        return float("nan"), float("nan")
    return float(hit["step"].iloc[0]), float(hit["wall_s"].iloc[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--collect-steps", type=int, default=3000)
    parser.add_argument("--budget", type=int, default=40000)
    parser.add_argument("--threshold-kmh", type=float, default=85.0)
    parser.add_argument("--skip-learning", action="store_true")
    parser.add_argument("--eval-episodes", type=int, default=8)
    args = parser.parse_args()
    print(f"highway3/dense, sensor input, compact network; {platform.machine()}, "
          f"{platform.python_version()}")
    print(f"\n{'actors':>6s} {'env steps/s (sum)':>18s} {'per actor':>10s} {'updates/s':>10s}")
    rates = {}
    for actors in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            log, wall = run("ray", args.collect_steps, Path(tmp), actors)
        per_actor = log.groupby("actor")["actor_steps_per_s"].median()
        rates[actors] = per_actor.sum()
        print(f"{actors:6d} {per_actor.sum():18.0f} {per_actor.mean():10.0f} "
              f"{log['updates_per_s'].iloc[-1]:10.1f}")
    print(f"scaling 2 vs 1 actor: {rates[2] / rates[1]:.2f}x")
    if args.skip_learning:
        return
    curves = {}
    print(f"\nsame budget ({args.budget} env steps): first time the mean speed of the last 20 "
          f"training episodes reaches {args.threshold_kmh:g} km/h")
    print(f"{'trainer':22s} {'wall s':>8s} {'at step':>8s} {'at wall s':>10s} "
          f"{'last 20 train km/h':>19s} {'held-out km/h':>14s}")
    for kind, label in (("single", "single process, 1 env"), ("ray", "Ray, 2 actors")):
        with tempfile.TemporaryDirectory() as tmp:
            log, wall = run(kind, args.budget, Path(tmp))
            held_out = held_out_speed(Path(tmp), args.eval_episodes)
        curves[label] = log
        step, at_wall = first_reach(log, args.threshold_kmh)
        final = log["avg_speed_kmh"].tail(20).mean()
        print(f"{label:22s} {wall:8.0f} {step:8.0f} {at_wall:10.0f} {final:19.1f} "
              f"{held_out:14.1f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, log in curves.items():
        ax.plot(log["step"], log["avg_speed_kmh"].rolling(20, min_periods=1).mean(), label=label)
    ax.axhline(args.threshold_kmh, color="grey", ls="--", lw=1)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean speed of last 20 episodes (km/h)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    Path("runs").mkdir(exist_ok=True)
    fig.savefig("runs/distributed_vs_single.png", dpi=110)
    print("curves: runs/distributed_vs_single.png")


if __name__ == "__main__":
    main()
