"""``paired.csv``: every agent against a baseline agent on the same episodes.

Agents run on the same seeds meet the same traffic, so their episodes are
paired samples: the per-episode difference to the baseline has much less
spread than either agent's KPI, and its interval separates agents whose own
(unpaired) intervals overlap. Within a scenario, an agent's row and the
baseline's row are a pair when they share :data:`PAIR_KEY`: the seed, the
episode and the ego (its index in a group; 0 alone), which with the scenario's label
(spec variants such as ``highway3/dense[safety=none]`` have their own) fix the SUMO
seed and so the traffic. The ``safety`` column is not part of the key: it says how the ego
was guarded, and an ego SUMO drives (``sumo``, ``keep_lane``) is always
guarded, also in a ``safety = "none"`` scenario, where it is the natural
baseline. Rows with ``reason=error`` take no part; a
row without a partner is left out and counted (``unpaired_agent``,
``unpaired_baseline``). Where ``episodes.csv`` repeats a key, its first row is
the one paired.

One row per (scenario, agent), the baseline's own included, with:

- ``scenario``, ``agent``, ``baseline``;
- ``episodes``: the agent's finished episodes; ``collision_episodes``: those
  with at least one collision; ``collision_rate`` = their share, with
  ``collision_rate_wilson95_low`` / ``_high``: the 95 % Wilson score interval
  (:func:`~lanesim.experiments.report.stats.wilson_interval`);
- ``pairs``, ``unpaired_agent``, ``unpaired_baseline`` (empty on the
  baseline's row, as is everything below);
- for each KPI of :data:`~lanesim.experiments.report.summary.SUMMARY_KPIS`, with
  d_i = agent − baseline in pair i: ``<kpi>_diff_pairs`` = n, the pairs where
  both have a value; ``<kpi>_diff_mean`` = d̄ = Σ d_i / n;
  ``<kpi>_diff_ci95_low`` / ``_high`` = d̄ ∓ t(0.975, n − 1) · s_d / √n with
  s_d² = Σ (d_i − d̄)² / (n − 1) (the paired t interval; empty below 2 pairs);
  and ``<kpi>_ratio_pairs`` / ``_ratio_mean`` / ``_ratio_ci95_low`` /
  ``_ratio_ci95_high``, the same for r_i = agent / baseline over the pairs
  whose baseline value is not 0 (the mean per-seed ratio, not the ratio of
  the means).

It is written atomically, like ``summary.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from lanesim.core.atomic import atomic_open
from lanesim.experiments.report.stats import mean_interval, wilson_interval
from lanesim.experiments.report.summary import MIN_EPISODES, SUMMARY_KPIS, group_order

PAIRED = "paired.csv"
#: What makes two rows of one scenario the same episode (the same traffic).
PAIR_KEY = ["seed", "episode", "ego"]
#: The egos of one group episode: their pairs are averaged before the interval.
GROUP_KEY = ["seed", "episode"]
#: Whole-number columns (empty on the baseline's row, so not plain ints).
COUNTS = ["episodes", "collision_episodes", "pairs", "unpaired_agent", "unpaired_baseline"]
#: (KPI, "ratio" or "diff", printed heading, decimals) of the printed table.
TABLE = [("avg_speed_kmh", "ratio", "speed ratio", 3),
         ("avg_speed_kmh", "diff", "speed Δ km/h", 1),
         ("overtakes", "diff", "overtakes Δ", 1),
         ("lane_changes_per_km", "diff", "lane changes/km Δ", 2),
         ("min_ttc_s", "diff", "min TTC Δ s", 1)]


def paired_columns() -> list[str]:
    columns = ["scenario", "agent", "baseline", "episodes", "collision_episodes",
               "collision_rate", "collision_rate_wilson95_low", "collision_rate_wilson95_high",
               "pairs", "unpaired_agent", "unpaired_baseline"]
    for kpi in SUMMARY_KPIS:
        for measure in ("diff", "ratio"):
            columns += [f"{kpi}_{measure}_{s}" for s in ("pairs", "mean", "ci95_low",
                                                         "ci95_high")]
    return columns


def compare_paired(episodes: pd.DataFrame, baseline: str,
                   order: Sequence[tuple[str, str]] | None = None) -> pd.DataFrame:
    """One row per (scenario, agent) of ``episodes`` against ``baseline`` (see the module)."""
    good = episodes[episodes["reason"] != "error"]
    rows = []
    for scenario, agent in group_order(episodes, order):
        mine = good[(good["scenario"] == scenario) & (good["agent"] == agent)]
        row: dict = {"scenario": scenario, "agent": agent, "baseline": baseline,
                     "episodes": len(mine), **_collision_rate(mine)}
        if agent != baseline:
            theirs = good[(good["scenario"] == scenario) & (good["agent"] == baseline)]
            row.update(_paired_row(mine.drop_duplicates(PAIR_KEY),
                                   theirs.drop_duplicates(PAIR_KEY)))
        rows.append(row)
    frame = pd.DataFrame(rows, columns=paired_columns())
    return frame.astype({c: "Int64" for c in paired_columns()
                         if c in COUNTS or c.endswith("_pairs")})


def _collision_rate(rows: pd.DataFrame) -> dict:
    counts = rows["collisions"].dropna() if "collisions" in rows else pd.Series(dtype=float)
    hits, n = int((counts >= 1).sum()), len(counts)
    low, high = wilson_interval(hits, n)
    return {"collision_episodes": hits, "collision_rate": hits / n if n else math.nan,
            "collision_rate_wilson95_low": low, "collision_rate_wilson95_high": high}


def _paired_row(mine: pd.DataFrame, theirs: pd.DataFrame) -> dict:
    both = mine.merge(theirs, on=PAIR_KEY, suffixes=("", "@baseline"))
    row = {"pairs": len(both), "unpaired_agent": len(mine) - len(both),
           "unpaired_baseline": len(theirs) - len(both)}
    for kpi in SUMMARY_KPIS:
        if kpi in both:
            kept = both[[kpi, f"{kpi}@baseline", *GROUP_KEY]].dropna(
                subset=[kpi, f"{kpi}@baseline"])
        else:
            kept = pd.DataFrame(columns=[kpi, f"{kpi}@baseline", *GROUP_KEY])
        agent = kept[kpi].to_numpy(dtype=float)
        base = kept[f"{kpi}@baseline"].to_numpy(dtype=float)
        nonzero = base != 0
        for measure, sample, keys in (("diff", agent - base, kept[GROUP_KEY]),
                                      ("ratio", agent[nonzero] / base[nonzero],
                                       kept[GROUP_KEY][nonzero])):
            mean, low, high = mean_interval(_group_means(sample, keys))
            row.update({f"{kpi}_{measure}_pairs": len(sample), f"{kpi}_{measure}_mean": mean,
                        f"{kpi}_{measure}_ci95_low": low, f"{kpi}_{measure}_ci95_high": high})
    return row


def _group_means(sample: np.ndarray, keys: pd.DataFrame) -> list[float]:
    """The pairs' values, averaged within each group of egos that shared an episode: the
    egos of one group drive in the same traffic, so their pairs are not independent and
    the interval is over groups (one ego per episode: the values themselves)."""
    if len(sample) == 0:
        return []
    frame = keys.reset_index(drop=True).assign(value=sample)
    means = frame.groupby(GROUP_KEY, sort=False)["value"].mean()
    return means.tolist()


def write_paired(paired: pd.DataFrame, path: Path) -> Path:
    with atomic_open(path, "w", newline="") as f:
        paired.to_csv(f, index=False)
    return path


def paired_table_rows(paired: pd.DataFrame) -> tuple[list[dict[str, str]], list[str]]:
    """``paired.csv`` as printable rows ('mean ± CI half-width') and their column names."""
    columns = ["scenario", "agent", "pairs"] + [h for _, _, h, _ in TABLE] + [
        "collision episodes"]
    rows = []
    for _, p in paired.iterrows():
        is_baseline = p["agent"] == p["baseline"]
        row = {"scenario": p["scenario"], "agent": p["agent"],
               "pairs": "baseline" if is_baseline else str(p["pairs"]),
               "collision episodes": _rate(p)}
        for kpi, measure, heading, decimals in TABLE:
            row[heading] = "-" if is_baseline else _mean_pm(
                p[f"{kpi}_{measure}_mean"], p[f"{kpi}_{measure}_ci95_high"], decimals,
                signed=measure == "diff")
        rows.append(row)
    return rows, columns


def _mean_pm(mean: float, high: float, decimals: int, signed: bool) -> str:
    if pd.isna(mean):
        return "-"
    text = f"{mean:+.{decimals}f}" if signed else f"{mean:.{decimals}f}"
    return text if pd.isna(high) else f"{text} ± {high - mean:.{decimals}f}"


def _rate(p: pd.Series) -> str:
    if not p["episodes"]:
        return "-"
    low, high = p["collision_rate_wilson95_low"], p["collision_rate_wilson95_high"]
    return f"{p['collision_episodes']}/{p['episodes']} ({100 * low:.1f}–{100 * high:.1f} %)"


def paired_notes(paired: pd.DataFrame) -> list[str]:
    """What the paired table's numbers are, and which rows were left out of the pairs."""
    if not len(paired):
        return []
    baseline = paired["baseline"].iloc[0]
    key = ", ".join(["scenario", *PAIR_KEY])
    notes = [f"paired with '{baseline}' on the same ({key}): ratio and Δ are means over the "
             "pairs of agent / baseline and agent − baseline; ± = half-width of the paired "
             "95 % Student-t interval (pairs − 1 degrees of freedom; no ± with 1 pair; the "
             "egos of a group episode share its traffic, so their pairs are averaged per "
             "episode first and the interval is over episodes); an interval clear of 1 "
             "(ratio) or 0 (Δ) separates the agent from the baseline",
             "collision episodes: episodes with at least one collision / episodes, (low–high) "
             "= 95 % Wilson score interval"]
    others = paired[paired["agent"] != paired["baseline"]]
    dropped = [f"{p['scenario']} / {p['agent']}: {p['unpaired_agent']} of its episodes and "
               f"{p['unpaired_baseline']} of the baseline's" for _, p in others.iterrows()
               if p["unpaired_agent"] or p["unpaired_baseline"]]
    if dropped:
        notes.append("left out, without a partner (missing or failed episodes): "
                     + "; ".join(dropped))
    zero = [f"{p['scenario']} / {p['agent']} "
            f"({p['avg_speed_kmh_diff_pairs'] - p['avg_speed_kmh_ratio_pairs']})"
            for _, p in others.iterrows()
            if p["avg_speed_kmh_ratio_pairs"] < p["avg_speed_kmh_diff_pairs"]]
    if zero:
        notes.append("speed ratio without the pairs where the baseline's speed is 0: "
                     + ", ".join(zero))
    few = [f"{p['scenario']} / {p['agent']} (pairs = {p['pairs']})"
           for _, p in others.iterrows() if p["pairs"] < MIN_EPISODES]
    if few:
        notes.append(f"warning: fewer than {MIN_EPISODES} pairs, intervals are too wide to "
                     f"rely on: {', '.join(few)}")
    return notes
