"""The seed study: what the DQN should look at — image, sensor or both, and which image.

Five input arms, each trained with 3 training seeds (7, 8, 9) on highway3/dense
with SUMO's guard on (safety ``sumo``) and the bundled guarded model's
hyperparameters (``scripts/train_bundled.py``) except the step budget:

- ``sensor``: 4 × 360 rays + ego;
- ``image``: 4 × 80×80 images of the full 100 m × 100 m frame, ego centred + ego;
- ``image_road``: 4 × 80×80 images of 30 m across × 120 m along the road, 70 % of
  it ahead (``studies/scenarios/highway3_dense_roadview.toml``) + ego;
- ``both`` / ``both_road``: the image arm's view plus the sensor + ego.

Every model is then driven greedily on 40 held-out seeds (100–139, never used in
training) next to ``sumo`` and ``keep_lane`` on the same seeds
(``studies/specs/seed_study.toml``, one ``lanesim batch``), and the table gives, per
arm, each training seed's paired speed ratio to ``sumo`` and the arm's mean with
the spread over its training seeds. Runs go to ``runs/seed_study/<arm>_seed<N>``
(a finished one is kept, a half-finished one resumed). Run:
``.venv/bin/python -m studies.seed_study [--train-only | --table-only]``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import re
import time
from pathlib import Path

from lanesim.agents.dqn.train import train
from lanesim.core import config
from lanesim.experiments.batch.run import run_batch
from lanesim.experiments.batch.spec import resolve
from lanesim.experiments.report.stats import mean_interval
from scripts.train_bundled import GUARDED

SPEC = Path("studies/specs/seed_study.toml")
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
RUN = re.compile(r"dqn:runs/seed_study/(?P<arm>\w+?)_seed(?P<seed>\d+)/checkpoint\.pt$")


def study_runs(spec_agents: list[str]) -> list[tuple[str, int, Path]]:
    """(arm, training seed, folder) of every DQN the spec evaluates, in spec order."""
    runs = []
    for agent in spec_agents:
        if not agent.startswith("dqn:"):
            continue
        match = RUN.match(agent)
        if match is None or match["arm"] not in ARMS:
            raise SystemExit(f"{SPEC}: agent {agent!r} is not runs/seed_study/<arm>_seed<N>"
                             f"/checkpoint.pt with an arm of {', '.join(ARMS)}")
        folder = Path(agent.removeprefix("dqn:")).parent
        runs.append((match["arm"], int(match["seed"]), folder))
    return runs


def train_missing(runs: list[tuple[str, int, Path]], steps: int) -> None:
    """Train every run without a finished checkpoint; resume a half-finished one."""
    for arm, seed, folder in sorted(runs, key=lambda r: (r[1], list(ARMS).index(r[0]))):
        if (folder / "done").exists():
            continue
        obs, scenario = ARMS[arm]
        cfg = dataclasses.replace(GUARDED, obs=obs, scenario=scenario, seed=seed,
                                  total_steps=steps, test_episodes=0)
        started = time.perf_counter()
        train(cfg, folder, resume=(folder / "checkpoint.pt").exists(), quiet=True,
              log=lambda *_: None)
        minutes = (time.perf_counter() - started) / 60
        (folder / "done").write_text(f"{steps} steps, {minutes:.1f} min\n")
        print(f"trained {folder} ({steps} steps, {minutes:.1f} min)", flush=True)


def table(paired_csv: Path, runs: list[tuple[str, int, Path]]) -> str:
    """The arm table from the batch's paired.csv (the guarded scenario)."""
    rows = {r["agent"]: r for r in csv.DictReader(paired_csv.open())}
    found = {(arm, seed): rows[f"dqn:{folder / 'checkpoint.pt'}"] for arm, seed, folder in runs
             if f"dqn:{folder / 'checkpoint.pt'}" in rows}
    ratio = {run: float(row["avg_speed_kmh_ratio_mean"]) for run, row in found.items()}
    lines = [f"{'arm':11s} {'seed':>4s} {'ratio to sumo':>14s} {'paired 95 % CI':>16s} "
             f"{'collision episodes':>18s}"]
    for arm in ARMS:
        seeds = sorted(seed for run_arm, seed in found if run_arm == arm)
        for seed in seeds:
            row = found[(arm, seed)]
            lines.append(f"{arm:11s} {seed:4d} {ratio[(arm, seed)]:14.3f} "
                         f"{float(row['avg_speed_kmh_ratio_ci95_low']):8.3f}–"
                         f"{float(row['avg_speed_kmh_ratio_ci95_high']):.3f} "
                         f"{row['collision_episodes']:>11s}/{row['episodes']}")
        if len(seeds) > 1:
            values = [ratio[(arm, seed)] for seed in seeds]
            mean, low, high = mean_interval(values)
            lines.append(f"{arm:11s} {'mean':>4s} {mean:14.3f} {low:8.3f}–{high:.3f} "
                         f"  (t over the training seeds; range {min(values):.3f}–"
                         f"{max(values):.3f})")
    keep = rows.get("keep_lane")
    if keep is not None:
        lines.append(f"{'keep_lane':11s} {'':4s} {float(keep['avg_speed_kmh_ratio_mean']):14.3f}"
                     f" {float(keep['avg_speed_kmh_ratio_ci95_low']):8.3f}–"
                     f"{float(keep['avg_speed_kmh_ratio_ci95_high']):.3f}")
    lines += ["", f"{'difference of speed ratios (paired by training seed)':54s} {'pairs':>5s} "
              f"{'mean':>7s} {'95 % CI':>17s}"]
    for first, second in CONTRASTS:
        diffs = [ratio[(a, seed)] - ratio[(b, seed)] for a, b in zip(first, second, strict=True)
                 for arm, seed in sorted(found) if arm == a and (b, seed) in ratio]
        if len(diffs) < 2:
            continue
        mean, low, high = mean_interval(diffs)
        name = f"{' + '.join(first)} − {' + '.join(second)}"
        lines.append(f"{name:54s} {len(diffs):5d} {mean:+7.3f} {low:+8.3f} … {high:+.3f}")
    return "\n".join(lines)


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
    runs = study_runs(list(config.read_toml(SPEC)["agents"]))
    if not args.table_only:
        train_missing(runs, args.steps)
        if args.train_only:
            return
    spec = resolve(SPEC)  # after training: it reads the checkpoints
    if not args.table_only:
        run_batch(spec, workers=args.workers, progress=False)
    seeds = f"{spec.seeds[0]}–{spec.seeds[-1]}"
    print(f"highway3/dense (safety sumo), {len(spec.seeds)} held-out seeds ({seeds}), "
          f"paired with sumo on each")
    print(table(spec.out / "paired.csv", runs))


if __name__ == "__main__":
    main()
