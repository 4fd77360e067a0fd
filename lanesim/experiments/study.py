"""The harness every training study shares: train what is missing, evaluate, tabulate.

A study compares *arms* (ways of training: inputs, a learner setting, ...) each trained
on several *training seeds*. Its runs live in ``<root>/<arm>_seed<N>/`` and are named in
a batch spec as ``dqn:<root>/<arm>_seed<N>/checkpoint.pt``. The harness

1. reads the runs from the spec's agents (:func:`study_runs`) or makes them
   (:func:`plan`),
2. trains every run that has not finished, resuming a half-finished one
   (:func:`train_missing`; a finished run has a ``done`` file with its wall minutes),
3. leaves the evaluation to one ``lanesim batch`` with ``baseline = "sumo"`` on held-out
   seeds (its ``paired.csv``), and
4. turns that ``paired.csv`` into the study's table (:func:`arm_table`): each run's
   paired speed ratio to the baseline, each arm's mean with a t interval over its
   training seeds, and differences between arms paired by training seed.

The studies themselves (``studies/*.py``) only say what their arms are.
"""

from __future__ import annotations

import csv
import re
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from lanesim.core.errors import LanesimError
from lanesim.experiments.report.stats import mean_interval

#: What a run's checkpoint is called inside its folder (``lanesim train`` writes it).
CHECKPOINT = "checkpoint.pt"
#: The file a finished run leaves: its wall minutes.
DONE = "done"


@dataclass(frozen=True)
class StudyRun:
    """One trained model of a study: its arm, its training seed and its folder."""

    arm: str
    seed: int
    folder: Path

    @property
    def agent(self) -> str:
        """The run's agent spec in a batch: ``dqn:<folder>/checkpoint.pt``."""
        return f"dqn:{self.folder / CHECKPOINT}"


def plan(root: Path, arms: Iterable[str], seeds: Iterable[int]) -> list[StudyRun]:
    """Every arm × training seed, seed by seed: ``<root>/<arm>_seed<N>``."""
    arms = list(arms)
    return [StudyRun(arm, seed, root / f"{arm}_seed{seed}") for seed in seeds for arm in arms]


def study_runs(agents: Sequence[str], root: Path, arms: Iterable[str]) -> list[StudyRun]:
    """The runs a spec's ``dqn:`` agents name, in spec order; other agents are skipped.

    A ``dqn:`` agent outside ``<root>/<arm>_seed<N>/checkpoint.pt`` (or of an unknown
    arm) is a LanesimError: the study could neither train nor tabulate it.
    """
    arms = list(arms)
    pattern = re.compile(rf"dqn:{re.escape(str(root))}/(?P<arm>\w+?)_seed(?P<seed>\d+)/"
                         rf"{re.escape(CHECKPOINT)}$")
    runs = []
    for agent in agents:
        if not agent.startswith("dqn:"):
            continue
        match = pattern.match(agent)
        if match is None or match["arm"] not in arms:
            raise LanesimError(agent, f"not {root}/<arm>_seed<N>/{CHECKPOINT}",
                               f"name a run of one of the arms: {', '.join(arms)}")
        runs.append(StudyRun(match["arm"], int(match["seed"]),
                             Path(agent.removeprefix("dqn:")).parent))
    return runs


def train_missing(runs: Sequence[StudyRun], train_run: Callable[[StudyRun, bool], object],
                  log: Callable[[str], None] = print) -> dict[StudyRun, float]:
    """Train every run without a ``done`` file; return each run's wall minutes.

    ``train_run(run, resume)`` trains one run into ``run.folder`` (``resume`` when a
    checkpoint of an interrupted run is there).
    """
    minutes = {}
    for run in runs:
        done = run.folder / DONE
        if not done.exists():
            started = time.perf_counter()
            train_run(run, (run.folder / CHECKPOINT).exists())
            done.write_text(f"{(time.perf_counter() - started) / 60:.2f}\n")
            log(f"trained {run.folder} in {float(done.read_text()):.1f} min")
        minutes[run] = float(done.read_text().split()[0])
    return minutes


def read_paired(paired_csv: Path) -> dict[str, dict[str, str]]:
    """``paired.csv`` (``lanesim batch`` with a baseline) by agent."""
    with paired_csv.open(newline="") as f:
        return {row["agent"]: row for row in csv.DictReader(f)}


def _ratio_cells(row: dict[str, str]) -> tuple[float, str]:
    mean = float(row["avg_speed_kmh_ratio_mean"])
    interval = (f"{float(row['avg_speed_kmh_ratio_ci95_low']):.3f}–"
                f"{float(row['avg_speed_kmh_ratio_ci95_high']):.3f}")
    return mean, interval


def arm_table(paired_csv: Path, runs: Sequence[StudyRun],
              contrasts: Sequence[tuple[Sequence[str], Sequence[str]]] = (),
              minutes: dict[StudyRun, float] | None = None,
              others: Sequence[str] = ("keep_lane",)) -> str:
    """The study's Markdown table from a batch's ``paired.csv``.

    One row per run found in the file (ratio to the baseline with its paired 95 %
    interval over the held-out seeds, collision episodes, training minutes when
    given), one ``mean`` row per arm with two or more training seeds (t interval over
    them), a row per other agent found (e.g. ``keep_lane``), then each contrast
    ``(first arms, second arms)``: the differences of the ratios of ``first[i]`` and
    ``second[i]`` trained on the same seed, pooled over ``i``, with their t interval.
    A contrast with fewer than two pairs is left out.
    """
    rows = read_paired(paired_csv)
    found = {(run.arm, run.seed): (run, rows[run.agent]) for run in runs if run.agent in rows}
    ratio = {key: float(row["avg_speed_kmh_ratio_mean"]) for key, (_, row) in found.items()}
    with_minutes = minutes is not None
    lines = ["| arm | training seed | ratio to baseline | paired 95 % CI | collision episodes |"
             + (" train min |" if with_minutes else ""),
             "|---|---|---|---|---|" + ("---|" if with_minutes else "")]
    arms = list(dict.fromkeys(run.arm for run in runs))
    for arm in arms:
        seeds = sorted(seed for run_arm, seed in found if run_arm == arm)
        for seed in seeds:
            run, row = found[(arm, seed)]
            mean, interval = _ratio_cells(row)
            lines.append(f"| {arm} | {seed} | {mean:.3f} | {interval} | "
                         f"{row['collision_episodes']}/{row['episodes']} |"
                         + (f" {minutes[run]:.1f} |" if with_minutes and run in minutes else
                            " |" if with_minutes else ""))
        if len(seeds) > 1:
            values = [ratio[(arm, seed)] for seed in seeds]
            mean, low, high = mean_interval(values)
            lines.append(f"| {arm} | mean of {len(seeds)} | {mean:.3f} | {low:.3f}–{high:.3f} "
                         f"(t over training seeds; range {min(values):.3f}–{max(values):.3f})"
                         " | |" + (" |" if with_minutes else ""))
    for name in others:
        if name in rows:
            mean, interval = _ratio_cells(rows[name])
            lines.append(f"| {name} | | {mean:.3f} | {interval} | "
                         f"{rows[name]['collision_episodes']}/{rows[name]['episodes']} |"
                         + (" |" if with_minutes else ""))
    differences = []
    for first, second in contrasts:
        diffs = [ratio[(a, seed)] - ratio[(b, seed)] for a, b in zip(first, second, strict=True)
                 for arm, seed in sorted(found) if arm == a and (b, seed) in ratio]
        if len(diffs) < 2:
            continue
        mean, low, high = mean_interval(diffs)
        differences.append(f"| {' + '.join(first)} − {' + '.join(second)} | {len(diffs)} | "
                           f"{mean:+.3f} | {low:+.3f} … {high:+.3f} |")
    if differences:
        lines += ["", "| difference of ratios, paired by training seed | pairs | mean | 95 % CI |",
                  "|---|---|---|---|", *differences]
    return "\n".join(lines)
