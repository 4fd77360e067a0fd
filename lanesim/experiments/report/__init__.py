"""Batch reports: ``summary.csv``, the PNG plots and the printed summary table.

:func:`build_report` rebuilds everything in a batch folder from its
``episodes.csv`` alone (the manifest, when present, only orders the rows the
way the spec listed scenarios and agents), so ``lanesim report DIR`` and the end
of ``lanesim batch`` produce the same files. Given a baseline agent it also
writes ``paired.csv`` (:mod:`lanesim.experiments.report.paired`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from lanesim.core.atomic import write_error
from lanesim.core.errors import LanesimError
from lanesim.experiments.episode_log import read_checked
from lanesim.experiments.report.paired import PAIRED, compare_paired, write_paired
from lanesim.experiments.report.plots import plot_distributions, plot_kpi_bars
from lanesim.experiments.report.summary import MIN_EPISODES, read_episodes, summarise, write_summary

EPISODES = "episodes.csv"
SUMMARY = "summary.csv"
PLOTS = ("kpi_bars.png", "distributions.png")
#: (summary KPI, printed heading, decimals) of the printed table.
#: The summary table's KPI columns (the README's results tables have the same ones).
TABLE_KPIS = [("avg_speed_kmh", "speed km/h", 1), ("overtakes", "overtakes", 1),
              ("overtaken_by", "overtaken by", 1),
              ("lane_changes_per_km", "lane changes/km", 2),
              ("collisions", "collisions/episode", 2), ("min_ttc_s", "min TTC s", 1),
              ("return", "return", 1)]


@dataclass
class Report:
    folder: Path
    summary: pd.DataFrame
    files: list[Path]
    #: ``paired.csv``'s rows when a baseline was named, else None.
    paired: pd.DataFrame | None = None


def build_report(folder: Path, baseline: str | None = None) -> Report:
    """Rebuild ``summary.csv`` and the plots of a batch folder from ``episodes.csv``,
    and ``paired.csv`` against ``baseline`` when one is named."""
    path = folder / EPISODES
    if not path.is_file():
        raise LanesimError(folder, f"no {EPISODES} here", "give a folder written by "
                           "'lanesim batch' (or 'lanesim run')")
    read_checked(path)  # a short or malformed row is refused at its line, never counted
    try:
        episodes = read_episodes(path)
    except (ValueError, pd.errors.ParserError) as err:
        raise LanesimError(path, f"unreadable CSV: {err}", "check the file") from None
    missing = {"scenario", "agent", "seed", "episode", "reason"} - set(episodes.columns)
    if missing:
        raise LanesimError(path, f"missing columns {', '.join(sorted(missing))}",
                           "is this an episodes.csv written by lanesim?")
    agents = sorted(set(episodes["agent"]))
    if baseline is not None and baseline not in agents:
        raise LanesimError(path, f"no episodes of the baseline agent '{baseline}'",
                           f"agents here: {', '.join(agents) or 'none'}")
    order = _spec_order(folder)
    summary = summarise(episodes, order)
    files = [_save(write_summary, summary, folder / SUMMARY)]
    paired = None
    if baseline is not None:
        paired = compare_paired(episodes, baseline, order)
        files.append(_save(write_paired, paired, folder / PAIRED))
    if len(summary):
        files.append(_save(plot_kpi_bars, summary, folder / PLOTS[0]))
        if (episodes["reason"] != "error").any():
            files.append(_save(plot_distributions, episodes, folder / PLOTS[1]))
    return Report(folder, summary, files, paired)


def _save(write, data, path: Path) -> Path:
    """``write(data, path)``; a full disk (any refusal) is one line, the old file kept."""
    try:
        return write(data, path)
    except OSError as err:
        raise write_error(path, err, f"the old {path.name} is kept; episodes.csv is "
                          "untouched, 'lanesim report' rebuilds it") from None


def _spec_order(folder: Path) -> list[tuple[str, str]]:
    try:
        spec = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))["spec"]
        return [(s["label"], a) for s in spec["scenarios"] for a in spec["agents"]]
    except (OSError, ValueError, KeyError, TypeError):
        return []


def table_rows(summary: pd.DataFrame) -> tuple[list[dict[str, str]], list[str]]:
    """The summary as printable rows ('mean ± CI half-width') and their column names."""
    columns = ["scenario", "agent", "n", "errors"] + [h for _, h, _ in TABLE_KPIS]
    rows = []
    for _, s in summary.iterrows():
        row = {"scenario": s["scenario"], "agent": s["agent"], "n": str(int(s["episodes"])),
               "errors": str(int(s["errors"]))}
        for kpi, heading, decimals in TABLE_KPIS:
            row[heading] = _mean_ci(s[f"{kpi}_mean"], s[f"{kpi}_ci95_high"], decimals)
        rows.append(row)
    return rows, columns


def _mean_ci(mean: float, high: float, decimals: int) -> str:
    if mean is None or math.isnan(mean):
        return "-"
    if high is None or math.isnan(high):
        return f"{mean:.{decimals}f}"
    return f"{mean:.{decimals}f} ± {high - mean:.{decimals}f}"


def table_notes(summary: pd.DataFrame) -> list[str]:
    """What ``±`` means, and a warning for rows with fewer than MIN_EPISODES episodes."""
    notes = ["± = half-width of the 95 % Student-t confidence interval of the mean over the "
             "row's n episodes (no ± with n = 1)"]
    few = [f"{s['scenario']} / {s['agent']} (n = {int(s['episodes'])})"
           for _, s in summary.iterrows() if int(s["episodes"]) < MIN_EPISODES]
    if few:
        notes.append(f"warning: fewer than {MIN_EPISODES} episodes, intervals are too wide to "
                     f"rely on: {', '.join(few)}")
    return notes


def markdown_table(rows: list[dict[str, str]], columns: list[str]) -> str:
    def cell(text: str) -> str:
        return str(text).replace("|", "\\|")

    right = [c not in ("scenario", "agent") for c in columns]
    lines = ["| " + " | ".join(columns) + " |",
             "|" + "|".join("---:" if r else "---" for r in right) + "|"]
    lines += ["| " + " | ".join(cell(row[c]) for c in columns) + " |" for row in rows]
    return "\n".join(lines)

