"""The observation study: what the DQN should look at — image, sensor or both, and which image.

Five input arms, each trained with 3 training seeds (7, 8, 9) on highway3/dense
with SUMO's guard on (safety ``sumo``) and the bundled guarded model's
hyperparameters (:data:`lanesim.agents.dqn.recipes.GUARDED`) except the step budget:

- ``sensor``: 4 × 360 rays + ego;
- ``image``: 4 × 80×80 images of the full 100 m × 100 m frame, ego centred + ego;
- ``image_road``: 4 × 80×80 images of 30 m across × 120 m along the road, 70 % of
  it ahead (``studies/scenarios/highway3_dense_roadview.toml``) + ego;
- ``both`` / ``both_road``: the image arm's view plus the sensor + ego.

Every model is then driven greedily on 40 held-out seeds (100–139, never used in
training) next to ``sumo`` and ``keep_lane`` on the same seeds
(``studies/specs/observation_study.toml``, one ``lanesim batch``), and the table gives, per
arm, each training seed's paired speed ratio to ``sumo`` and the arm's mean with
the spread over its training seeds. Runs go to ``runs/observation_study/<arm>_seed<N>``
(a finished one is kept, a half-finished one resumed). Run:
``.venv/bin/python studies/observation_study.py [--train-only | --table-only]``. The
harness (train what is missing, the table) is :mod:`lanesim.experiments.study`.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from lanesim.agents.dqn.recipes import GUARDED
from lanesim.agents.dqn.train import train
from lanesim.core import config
from lanesim.experiments import study
from lanesim.experiments.batch.run import run_batch
from lanesim.experiments.batch.spec import resolve

SPEC = Path("studies/specs/observation_study.toml")
ROOT = Path("runs/observation_study")
ROAD_VIEW = "studies/scenarios/highway3_dense_roadview.toml"
#: arm → (observation parts, the scenario it trains in: where the image view is set)
ARMS = {"sensor": ("sensor", GUARDED.scenario), "image": ("image", GUARDED.scenario),
        "image_road": ("image", ROAD_VIEW), "both": ("both", GUARDED.scenario),
        "both_road": ("both", ROAD_VIEW)}
STEPS = 50_000
#: arm differences the table gives, each paired by training seed (the pooled row
#: pairs both image kinds with their road view)
CONTRASTS = ((("image_road",), ("image",)), (("both_road",), ("both",)),
             (("image_road", "both_road"), ("image", "both")), (("image",), ("sensor",)),
             (("both",), ("sensor",)), (("both",), ("image",)), (("image_road",), ("sensor",)),
             (("both_road",), ("sensor",)), (("both_road",), ("image_road",)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=STEPS,
                        help=f"training steps per model (default {STEPS:,})")
    parser.add_argument("--workers", type=int, help="batch worker processes (default: cores)")
    only = parser.add_mutually_exclusive_group()
    only.add_argument("--train-only", action="store_true")
    only.add_argument("--table-only", action="store_true", help="print the table of a "
                      "finished batch")
    args = parser.parse_args()
    runs = study.study_runs(list(config.read_toml(SPEC)["agents"]), ROOT, ARMS)
    runs.sort(key=lambda run: (run.seed, list(ARMS).index(run.arm)))

    def train_run(run: study.StudyRun, resume: bool) -> None:
        obs, scenario = ARMS[run.arm]
        cfg = dataclasses.replace(GUARDED, obs=obs, scenario=scenario, seed=run.seed,
                                  total_steps=args.steps, test_episodes=0)
        train(cfg, run.folder, resume=resume, quiet=True, log=lambda *_: None)

    if not args.table_only:
        study.train_missing(runs, train_run)
        if args.train_only:
            return
    spec = resolve(SPEC)  # after training: it reads the checkpoints
    if not args.table_only:
        run_batch(spec, workers=args.workers, progress=False)
    seeds = f"{spec.seeds[0]}–{spec.seeds[-1]}"
    print(f"highway3/dense (safety sumo), {len(spec.seeds)} held-out seeds ({seeds}), "
          f"paired with sumo on each\n")
    print(study.arm_table(spec.out / "paired.csv", runs, CONTRASTS))


if __name__ == "__main__":
    main()
