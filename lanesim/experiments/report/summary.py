"""``summary.csv``: per scenario × agent, the mean, spread and 95 % CI of each KPI.

Rows with ``reason=error`` are counted (``errors``) but left out of every
statistic. For each KPI in :data:`SUMMARY_KPIS` the summary has ``<kpi>_n``
(episodes with a value: ``min_ttc_s`` is empty when the ego never closed in on
a leader), ``<kpi>_mean``, ``<kpi>_std`` (sample standard deviation, n − 1) and
``<kpi>_ci95_low`` / ``<kpi>_ci95_high`` = mean ∓ t(0.975, n − 1) · std / √n
(Student's t; empty when n < 2). It is written atomically.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from lanesim.core.atomic import atomic_open
from lanesim.env.rewards import TERMS
from lanesim.experiments.report.stats import t_critical

SUMMARY_KPIS = [
    "avg_speed_kmh", "avg_speed_mps", "distance_m", "overtakes", "overtaken_by",
    "lane_changes", "lane_changes_per_km", "collisions", "min_ttc_s", "return",
    *(f"reward_{term}" for term in TERMS), "steps", "sim_time_s", "wall_time_s",
]
REASONS = ["arrived", "collision", "timeout", "teleport"]
#: Fewer episodes (or pairs) than this per row make its intervals too wide to rely on.
MIN_EPISODES = 5
GROUP = ["scenario", "agent"]


def read_episodes(path: Path) -> pd.DataFrame:
    """``episodes.csv`` with the key columns typed (scenario and agent stay strings)."""
    frame = pd.read_csv(path, dtype={"scenario": str, "agent": str, "reason": str,
                                     "message": str}, keep_default_na=True)
    if "ego" not in frame:  # written before groups of egos: every row is ego 0
        frame["ego"] = 0
    for kpi in SUMMARY_KPIS:
        if kpi in frame:
            frame[kpi] = pd.to_numeric(frame[kpi], errors="coerce")
    return frame


def summarise(episodes: pd.DataFrame,
              order: Sequence[tuple[str, str]] | None = None) -> pd.DataFrame:
    """One row per (scenario, agent), in ``order`` first, then any others sorted."""
    rows = []
    for scenario, agent in group_order(episodes, order):
        mine = episodes[(episodes["scenario"] == scenario) & (episodes["agent"] == agent)]
        good = mine[mine["reason"] != "error"]
        row: dict = {"scenario": scenario, "agent": agent, "episodes": len(good),
                     "errors": int((mine["reason"] == "error").sum())}
        for reason in REASONS:
            row[f"reason_{reason}"] = int((good["reason"] == reason).sum())
        for kpi in SUMMARY_KPIS:
            values = good[kpi].dropna() if kpi in good else pd.Series(dtype=float)
            n = len(values)
            mean = float(values.mean()) if n else math.nan
            std = float(values.std(ddof=1)) if n > 1 else math.nan
            half = t_critical(n - 1) * std / math.sqrt(n) if n > 1 else math.nan
            row.update({f"{kpi}_n": n, f"{kpi}_mean": mean, f"{kpi}_std": std,
                        f"{kpi}_ci95_low": mean - half, f"{kpi}_ci95_high": mean + half})
        rows.append(row)
    return pd.DataFrame(rows, columns=summary_columns())


def group_order(episodes: pd.DataFrame,
                order: Sequence[tuple[str, str]] | None = None) -> list[tuple[str, str]]:
    """The (scenario, agent) pairs of ``episodes``: those in ``order``, then the rest sorted."""
    groups = list(dict.fromkeys(zip(episodes["scenario"], episodes["agent"], strict=True)))
    wanted = [g for g in (order or []) if g in set(groups)]
    return wanted + sorted(g for g in groups if g not in set(wanted))


def summary_columns() -> list[str]:
    columns = GROUP + ["episodes", "errors"] + [f"reason_{r}" for r in REASONS]
    for kpi in SUMMARY_KPIS:
        columns += [f"{kpi}_{s}" for s in ("n", "mean", "std", "ci95_low", "ci95_high")]
    return columns


def write_summary(summary: pd.DataFrame, path: Path) -> Path:
    with atomic_open(path, "w", newline="") as f:
        summary.to_csv(f, index=False)
    return path
