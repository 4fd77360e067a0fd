"""Does the learner thread learn as well as updates between env steps?

The pipelined trainer (:mod:`lanesim.agents.dqn.pipeline`, ``learner_lag`` = 8 here; 0, the
default, updates inline) keeps the replay ratio and the update schedule, but
the envs act with weights 8–11 updates old. This trains the bundled guarded model's recipe
(``scripts/train_bundled.py``: sensor + ego, 2 envs, safety ``sumo``) with the
learner inline (``learner_lag = 0``) and in its thread, on the same training
seeds (7–12) and step budget, then drives every model greedily on 40
held-out seeds (100–139) next to ``sumo`` (one ``lanesim batch``). The table
gives each model's paired speed ratio to ``sumo``, its training wall time, and
the thread − inline difference paired by training seed.

Runs go to ``runs/lag_study/<arm>_seed<N>`` (a finished one is kept). Run:
``.venv/bin/python -m studies.lag_study [--steps 50000]``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

from lanesim.agents.dqn.pipeline import MEASURED_LAG
from lanesim.agents.dqn.train import train
from lanesim.experiments.batch.run import run_batch
from lanesim.experiments.batch.spec import resolve
from lanesim.experiments.report.stats import mean_interval
from scripts.train_bundled import GUARDED

ROOT = Path("runs/lag_study")
ARMS = {"inline": 0, "thread": MEASURED_LAG}
SEEDS = (7, 8, 9, 10, 11, 12)


def folder(arm: str, seed: int) -> Path:
    return ROOT / f"{arm}_seed{seed}"


def train_missing(steps: int) -> dict[tuple[str, int], float]:
    """Train what is not finished; the wall minutes of every run (from its ``done`` file)."""
    minutes = {}
    for seed in SEEDS:
        for arm, lag in ARMS.items():
            out = folder(arm, seed)
            done = out / "done"
            if not done.exists():
                cfg = dataclasses.replace(GUARDED, seed=seed, total_steps=steps,
                                          test_episodes=0, learner_lag=lag)
                started = time.perf_counter()
                train(cfg, out, quiet=True, log=lambda *_: None)
                done.write_text(f"{(time.perf_counter() - started) / 60:.2f}\n")
                print(f"trained {out} in {float(done.read_text()):.1f} min", flush=True)
            minutes[(arm, seed)] = float(done.read_text())
    return minutes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50_000, help="training steps per model")
    parser.add_argument("--workers", type=int, help="batch worker processes (default: cores)")
    args = parser.parse_args()
    minutes = train_missing(args.steps)
    agents = [f"dqn:{folder(arm, seed) / 'checkpoint.pt'}" for seed in SEEDS for arm in ARMS]
    spec = resolve(None, {"scenarios": [GUARDED.scenario], "agents": [*agents, "sumo"],
                          "seeds": {"start": 100, "count": 40}, "episodes": 1,
                          "baseline": "sumo",
                          "out": str(ROOT / f"eval_seeds{SEEDS[0]}-{SEEDS[-1]}")})
    run_batch(spec, workers=args.workers, progress=False)
    rows = {r["agent"]: r for r in csv.DictReader((spec.out / "paired.csv").open())}
    ratio = {(arm, seed): float(rows[f"dqn:{folder(arm, seed) / 'checkpoint.pt'}"]
                                ["avg_speed_kmh_ratio_mean"]) for seed in SEEDS for arm in ARMS}
    print(f"{GUARDED.scenario}, sensor + ego, {args.steps:,} steps, 40 held-out seeds "
          "(100–139), paired with sumo on each")
    print("| arm | seed | ratio to sumo | paired 95 % CI | collision episodes | train min |")
    print("|---|---|---|---|---|---|")
    for seed in SEEDS:
        for arm in ARMS:
            row = rows[f"dqn:{folder(arm, seed) / 'checkpoint.pt'}"]
            print(f"| {arm} | {seed} | {ratio[(arm, seed)]:.3f} | "
                  f"{float(row['avg_speed_kmh_ratio_ci95_low']):.3f}–"
                  f"{float(row['avg_speed_kmh_ratio_ci95_high']):.3f} | "
                  f"{row['collision_episodes']}/{row['episodes']} | "
                  f"{minutes[(arm, seed)]:.1f} |")
    for arm in ARMS:
        mean, low, high = mean_interval([ratio[(arm, seed)] for seed in SEEDS])
        wall = sum(minutes[(arm, seed)] for seed in SEEDS) / len(SEEDS)
        print(f"| {arm} | mean | {mean:.3f} | {low:.3f}–{high:.3f} (t, training seeds) | | "
              f"{wall:.1f} |")
    diffs = [ratio[("thread", seed)] - ratio[("inline", seed)] for seed in SEEDS]
    mean, low, high = mean_interval(diffs)
    print(f"\nthread − inline, paired by training seed: {mean:+.3f} ({low:+.3f} … {high:+.3f})")


if __name__ == "__main__":
    main()
