"""The fidelity guard's comparison: which episodes pair with which, how a candidate's
KPIs differ from the reference's over the pairs (with a 95 % interval), and the table.

**Pairing.** A row pairs with the reference episode on seed :func:`pair_seed`: its
``seed`` plus its ``ego`` index. A single-ego episode (ego 0) pairs with the reference
on its own seed. A candidate with K spread egos runs one group episode on every K-th
seed (:func:`group_seeds`: ``first``, ``first + K``, …), and ego k of the group on seed
s pairs with the reference on seed s + k. So one reference run on the seeds
``first … first + n − 1`` serves every candidate, K egos or one; n must be a multiple of
K. Ego 0 starts where the single ego does, with its group's SUMO seed, so it shares the
warmed-up traffic and the start-lane draw of its reference episode, as a single-ego
candidate does; egos 1 … K−1 start further along the road and pair with independent
reference episodes.

**Intervals.** The egos of one group share its simulation (its traffic, its start lane),
so their differences are not independent: the pairs that share a group episode, on
either side, form one cluster (:func:`clusters`), their differences are averaged, and
the interval is the Student-t interval over the clusters (clusters − 1 degrees of
freedom), as in the batch report's paired tables. With one ego per episode every pair
is its own cluster and this is the ordinary paired t-interval.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

from lanesim.core.tables import format_table
from lanesim.experiments.fidelity.episodes import DRIVERS
from lanesim.experiments.report.stats import mean_interval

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


# -- pairing ---------------------------------------------------------------------


def pair_seed(row: dict) -> int:
    """The reference seed a row pairs with: its seed + its ego index (0 when absent)."""
    return int(row["seed"]) + int(row.get("ego") or 0)


def group_seeds(seeds: Sequence[int], egos: int) -> list[int]:
    """The seeds a candidate with ``egos`` egos per episode runs on: every ``egos``-th of
    ``seeds`` (all of them for one ego)."""
    return list(seeds)[::egos]


def egos_per_episode(rows: Sequence[dict]) -> int:
    """How many egos the rows' episodes had (1 for single-ego rows)."""
    return 1 + max((int(r.get("ego") or 0) for r in rows), default=0)


def clusters(seeds: Sequence[int], *sides: Sequence[dict]) -> list[int]:
    """Each paired seed's cluster label: seeds whose rows, on any side, came from one
    group episode (same ``seed``, other egos) are joined; a single-ego seed is its own."""
    parent = {seed: seed for seed in seeds}

    def root(seed: int) -> int:
        while parent[seed] != seed:
            seed = parent[seed]
        return seed

    for rows in sides:
        first_of_group: dict[int, int] = {}
        for row in rows:
            seed = pair_seed(row)
            if seed in parent:
                parent[root(seed)] = root(first_of_group.setdefault(int(row["seed"]), seed))
    return [root(seed) for seed in seeds]


def per_seed(rows: list[dict], agent: str, column: str, seeds: Sequence[int]) -> list[float]:
    """``column`` of ``agent``'s episodes in paired-seed order (:func:`pair_seed`); NaN
    where missing or failed.

    A lane-share column an episode lacks is a lane no truck was seen in: 0 when
    the episode saw trucks at all (else NaN: that seed has no share to pair).
    """
    by_seed = {pair_seed(r): r for r in rows if r["agent"] == agent and r["reason"] != "error"}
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


# -- statistics ----------------------------------------------------------------


@dataclass(frozen=True)
class Paired:
    """Candidate vs reference over the seeds where both have a value."""

    n: int
    reference_mean: float
    candidate_mean: float
    #: mean(candidate − reference) (over the clusters' means), ÷ the reference mean when
    #: relative
    estimate: float
    ci_low: float
    ci_high: float
    #: the independent clusters the interval rests on (n when every pair is its own)
    clusters: int = 0

    def passes(self, tolerance: float) -> bool:
        return abs(self.estimate) <= tolerance

    def note(self, tolerance: float) -> str:
        """Can this n tell? A CI wholly beyond the tolerance fails for sure; one wider
        than the tolerance band cannot tell a pass from a fail."""
        if self.ci_low > tolerance or self.ci_high < -tolerance:
            return "fails beyond the CI"
        return "not resolved at this n" if (self.ci_high - self.ci_low) / 2 > tolerance else ""


def paired(reference: Sequence[float], candidate: Sequence[float], relative: bool,
           cluster_of: Sequence[int] | None = None) -> Paired:
    """The paired mean difference with its 95 % t-interval (per seed: same index).

    ``cluster_of`` labels each index's cluster (pairs that shared a simulation): the
    differences are averaged within each cluster first and the interval is the
    t-interval over the clusters' means, as the batch report's paired tables do. By
    default every pair is its own cluster: the ordinary paired t-interval.
    """
    labels = range(len(reference)) if cluster_of is None else cluster_of
    pairs = [(r, c, g) for r, c, g in zip(reference, candidate, labels, strict=True)
             if math.isfinite(r) and math.isfinite(c)]
    n = len(pairs)
    if n == 0:
        return Paired(0, math.nan, math.nan, math.nan, math.nan, math.nan)
    ref_mean = statistics.fmean(r for r, _, _ in pairs)
    cand_mean = statistics.fmean(c for _, c, _ in pairs)
    by_cluster: dict[int, list[float]] = defaultdict(list)
    for r, c, g in pairs:
        by_cluster[g].append(c - r)
    mean_diff, low, _ = mean_interval([statistics.fmean(d) for d in by_cluster.values()])
    half = mean_diff - low if len(by_cluster) > 1 else math.inf
    scale = 1.0
    if relative:
        if ref_mean == 0.0:  # nothing to scale by: identical zeros agree, anything else fails
            scale = 1.0 if cand_mean == 0.0 and half == 0.0 else math.nan
        else:
            scale = abs(ref_mean)
    return Paired(n, ref_mean, cand_mean, mean_diff / scale, (mean_diff - half) / scale,
                  (mean_diff + half) / scale, len(by_cluster))


def compare(reference: list[dict], candidate: list[dict],
            seeds: Sequence[int]) -> list[tuple[str, Criterion, Paired]]:
    """Every (driver, criterion) check; lane shares for each lane trucks were seen in."""
    share_lanes = sorted({c for r in reference + candidate for c in r
                          if c.startswith("truck_share_lane")})
    criteria = list(CRITERIA) + [
        Criterion(f"truck share lane {c.removeprefix('truck_share_lane')} (%)", c,
                  SHARE_TOLERANCE_POINTS, relative=False) for c in share_lanes]
    cluster_of = clusters(seeds, reference, candidate)
    checks = []
    for agent in DRIVERS:
        for crit in criteria:
            if agent not in crit.drivers:
                continue
            ref, cand = (per_seed(rows, agent, crit.column, seeds)
                         for rows in (reference, candidate))
            if not crit.relative:  # shares are compared in percentage points
                ref, cand = [100 * v for v in ref], [100 * v for v in cand]
            checks.append((agent, crit, paired(ref, cand, crit.relative, cluster_of)))
    return checks


def table(checks: list[tuple[str, Criterion, Paired]], base: str = "reference",
          verdict: bool = True) -> tuple[str, bool]:
    """The checks as a text table (``base``: the column name of the side compared
    with; without ``verdict``, no tolerance, verdict or note columns). ``n`` counts the
    pairs, and the groups the interval rests on where pairs shared a group episode."""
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
            "driver": agent, "criterion": crit.label,
            "n": p.n if p.clusters == p.n else
            f"{p.n} ({p.clusters} group{'s' if p.clusters != 1 else ''})",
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
