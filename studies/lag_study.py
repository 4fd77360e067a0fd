"""Does the learner thread learn as well as updates between env steps?

The pipelined trainer (:mod:`lanesim.agents.dqn.pipeline`, ``learner_lag`` = 8 here; 0, the
default, updates inline) keeps the replay ratio and the update schedule, but
the envs act with weights 8–11 updates old. This trains the bundled guarded model's recipe
(:data:`lanesim.agents.dqn.recipes.GUARDED`: sensor + ego, 2 envs, safety ``sumo``) with the
learner inline (``learner_lag = 0``) and in its thread, on the same training
seeds (7–12) and step budget, then drives every model greedily on 40
held-out seeds (100–139) next to ``sumo`` (one ``lanesim batch``). The table
gives each model's paired speed ratio to ``sumo``, its training wall time, and
the thread − inline difference paired by training seed.

Runs go to ``runs/lag_study/<arm>_seed<N>`` (a finished one is kept). Run:
``.venv/bin/python studies/lag_study.py [--steps 50000]``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from lanesim.agents.dqn.pipeline import MEASURED_LAG
from lanesim.agents.dqn.recipes import GUARDED
from lanesim.agents.dqn.train import train
from lanesim.experiments import study
from lanesim.experiments.batch.run import run_batch
from lanesim.experiments.batch.spec import resolve

ROOT = Path("runs/lag_study")
ARMS = {"inline": 0, "thread": MEASURED_LAG}
SEEDS = (7, 8, 9, 10, 11, 12)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50_000, help="training steps per model")
    parser.add_argument("--workers", type=int, help="batch worker processes (default: cores)")
    args = parser.parse_args()
    runs = study.plan(ROOT, ARMS, SEEDS)

    def train_run(run: study.StudyRun, resume: bool) -> None:
        cfg = dataclasses.replace(GUARDED, seed=run.seed, total_steps=args.steps,
                                  test_episodes=0, learner_lag=ARMS[run.arm])
        train(cfg, run.folder, resume=resume, quiet=True, log=lambda *_: None)

    minutes = study.train_missing(runs, train_run)
    spec = resolve(None, {"scenarios": [GUARDED.scenario],
                          "agents": [*(run.agent for run in runs), "sumo"],
                          "seeds": {"start": 100, "count": 40}, "episodes": 1,
                          "baseline": "sumo",
                          "out": str(ROOT / f"eval_seeds{SEEDS[0]}-{SEEDS[-1]}")})
    run_batch(spec, workers=args.workers, progress=False)
    print(f"{GUARDED.scenario}, sensor + ego, {args.steps:,} steps, 40 held-out seeds "
          "(100–139), paired with sumo on each\n")
    print(study.arm_table(spec.out / "paired.csv", runs, [(("thread",), ("inline",))],
                          minutes=minutes))


if __name__ == "__main__":
    main()
