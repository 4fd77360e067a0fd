"""The fidelity guard: do the fast simulation settings leave the ego's traffic unchanged?

Runs the two SUMO-driven baselines (``sumo``: SUMO's own driver; ``keep_lane``)
on the same seeds under the reference settings (``[episode] reference = true``:
0.1 s steps, the whole road, a simulated warm-up) and under each candidate
setting (by default the scenario as shipped; more with ``--config``), then
compares them seed by seed (paired): mean ego speed within ±3 %, overtakes
within ±10 %, lane changes per km within ±15 % (``sumo`` only: ``keep_lane``
changes lanes only when forced), mean vehicles within 100 m of the ego within
±5 %, and each lane's share of the trucks within 100 m within ±5 points. A
criterion passes when its point estimate is inside the tolerance; its paired
95 % Student-t interval is printed beside it, flagged "not resolved at this n"
when it is wider than the tolerance (unless it lies wholly beyond it). Per-episode
rows go to ``runs/fidelity/<scenario>-<config>.csv`` (``--rescore`` prints the
tables from them again); the exit status is 0 when every criterion of every
candidate passes.

``--against shipped`` also prints each other candidate against ``shipped`` (the
same seeds, the same warmed-up starting states), which isolates what that
candidate adds on top of the shipped settings with much narrower intervals;
those tables inform, the verdict is always against the reference.
``--rescore --rows-from DIR`` pools the rows of runs on other seeds (written to
DIR by the same command with another ``--first-seed``) with those in ``--out``.
Run: ``.venv/bin/python studies/fidelity.py [--scenario highway3/dense] [--seeds 40]
[--config 'step0.25={"episode":{"step_length_s":0.25}}'] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing
import re
import statistics
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lanesim.core.scenario import merge_overrides
from lanesim.core.tables import format_table
from lanesim.env.actions import Action
from lanesim.experiments.report.stats import t_critical

#: baseline agent name → the env's ego driver.
DRIVERS = {"sumo": "sumo", "keep_lane": "sumo_keep_lane"}
REFERENCE = {"episode": {"reference": True}}
#: The observation does not steer a SUMO-driven ego; skipping the image saves time.
BASE_OVERRIDES = {"observation": {"image": False}}
NEAR_M = 100.0
TRUCK_PREFIX = "truck"
SHARE_TOLERANCE_POINTS = 5.0


@dataclass(frozen=True)
class Criterion:
    label: str
    column: str
    tolerance: float  # relative (0.03 = 3 %) or, for lane shares, percentage points
    drivers: tuple[str, ...] = tuple(DRIVERS)
    relative: bool = True


CRITERIA = (
    Criterion("mean speed (m/s)", "avg_speed_mps", 0.03),
    Criterion("overtakes / episode", "overtakes", 0.10),
    Criterion("lane changes / km", "lane_changes_per_km", 0.15, drivers=("sumo",)),
    Criterion("vehicles within 100 m", "vehicles_within_100m", 0.05),
)


# -- statistics ----------------------------------------------------------------


@dataclass(frozen=True)
class Paired:
    """Candidate vs reference over the seeds where both have a value."""

    n: int
    reference_mean: float
    candidate_mean: float
    #: mean(candidate − reference), ÷ the reference mean when relative
    estimate: float
    ci_low: float
    ci_high: float

    def passes(self, tolerance: float) -> bool:
        return abs(self.estimate) <= tolerance

    def note(self, tolerance: float) -> str:
        """Can this n tell? A CI wholly beyond the tolerance fails for sure; one wider
        than the tolerance band cannot tell a pass from a fail."""
        if self.ci_low > tolerance or self.ci_high < -tolerance:
            return "fails beyond the CI"
        return "not resolved at this n" if (self.ci_high - self.ci_low) / 2 > tolerance else ""


def paired(reference: Sequence[float], candidate: Sequence[float], relative: bool) -> Paired:
    """The paired mean difference with its 95 % t-interval (per seed: same index)."""
    pairs = [(r, c) for r, c in zip(reference, candidate, strict=True)
             if math.isfinite(r) and math.isfinite(c)]
    n = len(pairs)
    if n == 0:
        return Paired(0, math.nan, math.nan, math.nan, math.nan, math.nan)
    ref_mean = statistics.fmean(r for r, _ in pairs)
    cand_mean = statistics.fmean(c for _, c in pairs)
    diffs = [c - r for r, c in pairs]
    mean_diff = statistics.fmean(diffs)
    half = t_critical(n - 1) * statistics.stdev(diffs) / math.sqrt(n) if n > 1 else math.inf
    scale = 1.0
    if relative:
        if ref_mean == 0.0:  # nothing to scale by: identical zeros agree, anything else fails
            scale = 1.0 if cand_mean == 0.0 and half == 0.0 else math.nan
        else:
            scale = abs(ref_mean)
    return Paired(n, ref_mean, cand_mean, mean_diff / scale, (mean_diff - half) / scale,
                  (mean_diff + half) / scale)


def vehicles_within(ego_centre_m: Sequence[float], centres_m: np.ndarray,
                    radius_m: float = NEAR_M) -> np.ndarray:
    """Mask of the vehicles whose centre is within ``radius_m`` of the ego's centre."""
    if len(centres_m) == 0:
        return np.zeros(0, dtype=bool)
    return np.hypot(*(np.asarray(centres_m) - np.asarray(ego_centre_m)).T) <= radius_m


def lane_shares(lane_counts: Counter, lanes: Sequence[int]) -> dict[int, float]:
    """Each lane's fraction of the pooled counts (NaN for every lane when there are none)."""
    total = sum(lane_counts.values())
    return {lane: lane_counts.get(lane, 0) / total if total else math.nan for lane in lanes}


# -- episodes (in worker processes) ---------------------------------------------


class TrafficProbe:
    """IDLE (ignored: SUMO drives the ego), sampling the ego's surroundings each decision.

    ``run_episode`` calls ``act`` once per decision, so the probe sees the
    state at the start of every decision without a second episode loop.
    """

    def __init__(self, env, name: str) -> None:
        self.env, self.name = env, name
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.near_counts: list[int] = []
        self.truck_lanes: Counter = Counter()

    def act(self, obs, info=None) -> int:
        snap = self.env.unwrapped.snapshot
        if snap is not None and snap.ego is not None:
            nb = snap.neighbours
            near = vehicles_within(snap.ego.centre_m, nb.centres_m())
            self.near_counts.append(int(near.sum()))
            self.truck_lanes.update(int(lane) for lane, type_id, close
                                    in zip(nb.lane_index, nb.type_ids, near, strict=True)
                                    if close and type_id.startswith(TRUCK_PREFIX))
        return int(Action.IDLE)

    def measures(self) -> dict[str, float]:
        row = {"vehicles_within_100m": statistics.fmean(self.near_counts)
               if self.near_counts else math.nan,
               "truck_samples": sum(self.truck_lanes.values())}
        lanes = range(max(self.truck_lanes, default=-1) + 1)
        row.update({f"truck_share_lane{k}": v for k, v in
                    lane_shares(self.truck_lanes, lanes).items()})
        return row


_env = None
_env_key: tuple | None = None


def _init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)
    if "torch" in sys.modules:  # the SUMO drivers never load it; keep it at one thread if so
        sys.modules["torch"].set_num_threads(1)


def _env_for(scenario: str, overrides: dict, agent: str):
    """This worker's one env (libsumo: one simulation per process), kept across episodes."""
    global _env, _env_key
    from lanesim.env import LanesimEnv

    key = (scenario, json.dumps(overrides, sort_keys=True), agent)
    if _env_key != key:
        _close_env()
        _env = LanesimEnv(scenario, ego_driver=DRIVERS[agent], overrides=overrides)
        _env_key = key
    return _env


def _close_env() -> None:
    global _env, _env_key
    if _env is not None:
        _env.close()
    _env, _env_key = None, None


def settings(scenario) -> dict[str, object]:
    """The simulation settings in force (``episode.reference`` overrules the others)."""
    window = scenario.window
    return {"step_length_s": scenario.step_length_s, "reset_mode": scenario.reset_mode,
            "window": f"{window.behind_m:g} m behind, {window.ahead_m:g} m ahead"
            if window else "whole road"}


def run_task(task: tuple[str, str, dict, str, int]) -> dict:
    """One episode of ``(config, scenario, overrides, agent, seed)`` → its row."""
    from lanesim.env.episode import error_row, run_episode

    config, scenario, overrides, agent, seed = task
    try:
        env = _env_for(scenario, overrides, agent)
        probe = TrafficProbe(env, agent)
        row = {**run_episode(env, probe, seed, 0), **probe.measures(), **settings(env.scenario)}
    except Exception as err:  # one failed episode is reported and fails the guard
        _close_env()
        row = error_row(scenario, agent, seed, 0, f"{type(err).__name__}: {err}")
    return {"config": config, **row}


# -- the comparison --------------------------------------------------------------


def per_seed(rows: list[dict], agent: str, column: str, seeds: Sequence[int]) -> list[float]:
    """``column`` of ``agent``'s episodes in seed order; NaN where missing or failed.

    A lane-share column an episode lacks is a lane no truck was seen in: 0 when
    the episode saw trucks at all (else NaN: that seed has no share to pair).
    """
    by_seed = {int(r["seed"]): r for r in rows if r["agent"] == agent and r["reason"] != "error"}
    values = []
    for seed in seeds:
        row = by_seed.get(seed, {})
        raw = row.get(column, "")  # rows read back from a CSV hold "" where a value was absent
        if raw == "":
            saw_trucks = float(row.get("truck_samples") or 0) > 0
            values.append(0.0 if column.startswith("truck_share_lane") and saw_trucks
                          else math.nan)
        else:
            values.append(float(raw))
    return values


def compare(reference: list[dict], candidate: list[dict],
            seeds: Sequence[int]) -> list[tuple[str, Criterion, Paired]]:
    """Every (driver, criterion) check; lane shares for each lane trucks were seen in."""
    share_lanes = sorted({c for r in reference + candidate for c in r
                          if c.startswith("truck_share_lane")})
    criteria = list(CRITERIA) + [
        Criterion(f"truck share lane {c.removeprefix('truck_share_lane')} (%)", c,
                  SHARE_TOLERANCE_POINTS, relative=False) for c in share_lanes]
    checks = []
    for agent in DRIVERS:
        for crit in criteria:
            if agent not in crit.drivers:
                continue
            ref, cand = (per_seed(rows, agent, crit.column, seeds)
                         for rows in (reference, candidate))
            if not crit.relative:  # shares are compared in percentage points
                ref, cand = [100 * v for v in ref], [100 * v for v in cand]
            checks.append((agent, crit, paired(ref, cand, crit.relative)))
    return checks


def table(checks: list[tuple[str, Criterion, Paired]], base: str = "reference",
          verdict: bool = True) -> tuple[str, bool]:
    """The checks as a text table (``base``: the column name of the side compared
    with; without ``verdict``, no tolerance, verdict or note columns)."""
    rows, all_pass = [], True
    for agent, crit, p in checks:
        ok = p.n > 0 and p.passes(crit.tolerance)
        all_pass &= ok
        unit = "%" if crit.relative else " pt"
        scale = 100 if crit.relative else 1
        change = f"{scale * p.estimate:+.1f}{unit}"
        if crit.relative and p.reference_mean:
            change = f"×{p.candidate_mean / p.reference_mean:.3f} ({change})"
        rows.append({
            "driver": agent, "criterion": crit.label, "n": p.n,
            base: f"{p.reference_mean:.2f}", "candidate": f"{p.candidate_mean:.2f}",
            "change": change,
            "95 % CI": f"[{scale * p.ci_low:+.1f}, {scale * p.ci_high:+.1f}]{unit}",
            "tolerance": f"±{scale * crit.tolerance:g}{unit}",
            "verdict": "PASS" if ok else "FAIL",
            "note": p.note(crit.tolerance)})
        if not verdict:
            for column in ("tolerance", "verdict", "note"):
                del rows[-1][column]
    return format_table(rows, list(rows[0]) if rows else []), all_pass


def write_rows(rows: list[dict], path: Path) -> None:
    columns = list(dict.fromkeys(c for r in rows for c in r))  # every column any row has
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(sorted(rows, key=lambda r: (r["agent"], int(r["seed"]))))


def _config(text: str) -> tuple[str, dict]:
    name, sep, spec = text.partition("=")
    if not sep or not re.fullmatch(r"[A-Za-z0-9._-]+", name):
        raise argparse.ArgumentTypeError(f"{text!r}: write NAME=JSON, NAME of letters, "
                                         "digits, '.', '_' or '-'")
    try:
        overrides = json.loads(spec)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{name}: not JSON: {err}") from None
    if not isinstance(overrides, dict) or not all(isinstance(v, dict) for v in overrides.values()):
        raise argparse.ArgumentTypeError(f"{name}: give {{section: {{key: value}}}}")
    return name, overrides


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="highway3/dense")
    parser.add_argument("--seeds", type=int, default=40, help="episodes per driver and config")
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--config", type=_config, action="append", default=[],
                        metavar="NAME=JSON", help="a candidate setting besides 'shipped'")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--duration", type=float, default=None,
                        help="episode.duration_s for every config (default: the scenario's)")
    parser.add_argument("--out", type=Path, default=Path("runs/fidelity"))
    parser.add_argument("--reuse", action="append", default=[], metavar="NAME",
                        help="read this config's rows from an earlier run's CSV instead of "
                        "running it again (e.g. the slow reference)")
    parser.add_argument("--rescore", action="store_true", help="run nothing: print the "
                        "tables from the CSVs the same command wrote before")
    parser.add_argument("--rows-from", action="append", default=[], type=Path, metavar="DIR",
                        help="with --rescore: also read the rows of a run on other seeds "
                        "written to DIR (give --first-seed/--seeds spanning all of them)")
    parser.add_argument("--against", metavar="NAME", default=None,
                        help="also compare every other candidate with this one (e.g. "
                        "shipped): informative, not part of the verdict")
    options = parser.parse_args(args)
    if options.rows_from and not options.rescore:
        parser.error("--rows-from goes with --rescore")
    return options


def main(options: argparse.Namespace) -> int:
    seeds = list(range(options.first_seed, options.first_seed + options.seeds))
    common = merge_overrides(BASE_OVERRIDES, {"episode": {"duration_s": options.duration}}
                   if options.duration else {})
    configs = {"reference": REFERENCE, "shipped": {}, **dict(options.config)}
    results: dict[str, list[dict]] = {}
    speed: dict[str, str] = {}
    csv_path = {name: options.out / f"{options.scenario.replace('/', '_')}-{name}.csv"
                for name in configs}
    if options.against is not None and options.against not in configs:
        print(f"--against {options.against}: not one of {', '.join(configs)}")
        return 2
    if options.rescore:
        for name, path in csv_path.items():
            results[name] = []
            for folder in [options.out, *options.rows_from]:
                with (folder / path.name).open(newline="") as f:
                    results[name] += list(csv.DictReader(f))
            speed[name] = "rows from " + ", ".join(
                str(folder / path.name) for folder in [options.out, *options.rows_from])
        return report(options.scenario, seeds, results, speed, options.against)
    with multiprocessing.get_context("spawn").Pool(options.workers, _init_worker) as pool:
        for name, overrides in configs.items():
            if name in options.reuse:  # rows of an earlier run with the same seeds
                with csv_path[name].open(newline="") as f:
                    results[name] = list(csv.DictReader(f))
                if sorted({int(r["seed"]) for r in results[name]}) != seeds:
                    print(f"{name}: {csv_path[name]} holds other seeds; run it again")
                    return 2
                speed[name] = f"rows from {csv_path[name]}"
                continue
            tasks = [(name, options.scenario, merge_overrides(common, overrides), agent, seed)
                     for agent in DRIVERS for seed in seeds]
            start = time.perf_counter()
            results[name] = rows = list(pool.imap_unordered(run_task, tasks))
            wall_s = time.perf_counter() - start
            write_rows(rows, csv_path[name])
            ok = [r for r in rows if r["reason"] != "error"]
            used = ok[0] if ok else {}
            speed[name] = (f"{wall_s:.0f} s wall for {len(rows)} episodes "
                           f"({len(rows) - len(ok)} failed), "
                           f"{sum(int(r['steps']) for r in ok) / wall_s:.0f} decisions/s")
            print(f"{name}: {json.dumps(overrides)} → step {used.get('step_length_s')} s, "
                  f"{used.get('reset_mode')}, {used.get('window')}; {speed[name]} with "
                  f"{options.workers} workers", flush=True)
    return report(options.scenario, seeds, results, speed, options.against)


def report(scenario: str, seeds: list[int], results: dict[str, list[dict]],
           speed: dict[str, str], against: str | None = None) -> int:
    """Print each candidate's table against the reference (and, with ``against``,
    against that candidate too); 0 when everything passes against the reference."""
    everything_passes = True
    for name in list(results)[1:]:
        text, ok = table(compare(results["reference"], results[name], seeds))
        failed = any(r["reason"] == "error" for r in results[name] + results["reference"])
        everything_passes &= ok and not failed
        print(f"\n{scenario}: {name} vs reference, {len(seeds)} paired seeds "
              f"({seeds[0]}..{seeds[-1]}); {name}: {speed[name]}; reference: "
              f"{speed['reference']}{'; episodes FAILED' if failed else ''}")
        print(text)
    for name in list(results)[1:] if against else []:
        if name == against:
            continue
        text, _ = table(compare(results[against], results[name], seeds), against, verdict=False)
        print(f"\n{scenario}: {name} vs {against} — what {name} adds on top of {against}, "
              f"{len(seeds)} paired seeds; informative: the verdict above is against the "
              f"reference")
        print(text)
    return 0 if everything_passes else 1


if __name__ == "__main__":
    sys.exit(main(get_options()))
