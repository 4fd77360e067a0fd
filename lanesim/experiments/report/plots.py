"""Report figures (PNG): KPI bars with 95 % CIs, and per-episode distributions.

Drawn with matplotlib's object API on the Agg canvas (no pyplot, no display,
no global backend switch), each written atomically. ``kpi_bars.png`` shows the
mean of each headline KPI per scenario (groups) and agent (colours) with its
confidence interval; ``distributions.png`` shows every episode's speed,
overtakes and lane changes as box plots with the episodes as dots.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from lanesim.core.atomic import atomic_open

BAR_KPIS = [("avg_speed_kmh", "mean speed (km/h)"), ("overtakes", "overtakes"),
            ("overtaken_by", "overtaken by"), ("lane_changes", "lane changes"),
            ("collisions", "collisions"), ("min_ttc_s", "min TTC (s)")]
DISTRIBUTION_KPIS = [("avg_speed_kmh", "mean speed (km/h)"), ("overtakes", "overtakes"),
                     ("lane_changes", "lane changes")]
_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#17becf"]


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    return path


def _colour(i: int) -> str:
    return _COLOURS[i % len(_COLOURS)]


def plot_kpi_bars(summary: pd.DataFrame, path: Path) -> Path:
    scenarios = list(dict.fromkeys(summary["scenario"]))
    agents = list(dict.fromkeys(summary["agent"]))
    width = 0.8 / max(len(agents), 1)
    cols = 3
    rows = math.ceil(len(BAR_KPIS) / cols)
    fig = Figure(figsize=(max(11.0, 1.6 * len(scenarios) * cols), 3.6 * rows + 0.8),
                 layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    x = np.arange(len(scenarios))
    for ax, (kpi, title) in zip(axes, BAR_KPIS, strict=False):
        for i, agent in enumerate(agents):
            mine = summary[summary["agent"] == agent].set_index("scenario").reindex(scenarios)
            mean = mine[f"{kpi}_mean"].to_numpy(dtype=float)
            half = (mine[f"{kpi}_ci95_high"] - mine[f"{kpi}_mean"]).to_numpy(dtype=float)
            ax.bar(x + (i - (len(agents) - 1) / 2) * width, np.nan_to_num(mean), width,
                   yerr=np.nan_to_num(half), capsize=3, color=_colour(i), label=agent,
                   error_kw={"elinewidth": 1.0, "ecolor": "#333333"})
        ax.set_title(title)
        ax.set_ylim(bottom=0)  # every KPI drawn here is >= 0; the CSV keeps the full interval
        ax.set_xticks(x, [_wrap(s) for s in scenarios], fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    for ax in axes[len(BAR_KPIS):]:
        ax.set_visible(False)
    counts = ", ".join(f"{a} {int(summary.loc[summary['agent'] == a, 'episodes'].min())}"
                       for a in agents)
    fig.suptitle(kpi_bars_title(counts, fig.get_figwidth()), fontsize=10)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
               ncols=max(len(agents), 1), frameon=False)
    return _save(fig, path)


#: Characters of a 10-point title per inch of figure width (DejaVu Sans, with a margin).
TITLE_CHARS_PER_INCH = 11


def kpi_bars_title(counts: str, width_in: float) -> str:
    """The KPI bars' title, wrapped to the figure's width (long agent names, such as a
    checkpoint's path, ran off both edges)."""
    text = ("KPI means with 95 % confidence intervals (Student t); episodes per bar "
            f"(fewest): {counts}")
    return textwrap.fill(text, width=int(width_in * TITLE_CHARS_PER_INCH),
                         break_on_hyphens=False)


def plot_distributions(episodes: pd.DataFrame, path: Path) -> Path:
    good = episodes[episodes["reason"] != "error"]
    scenarios = list(dict.fromkeys(good["scenario"]))
    agents = list(dict.fromkeys(good["agent"]))
    fig = Figure(figsize=(max(6.0, 0.9 * len(agents) * len(scenarios) + 3.0),
                          3.0 * len(DISTRIBUTION_KPIS) + 0.6), layout="constrained")
    axes = fig.subplots(len(DISTRIBUTION_KPIS), max(len(scenarios), 1), squeeze=False)
    jitter = np.random.default_rng(0)  # a fixed jitter: the same data draws the same picture
    for r, (kpi, title) in enumerate(DISTRIBUTION_KPIS):
        for c, scenario in enumerate(scenarios):
            ax = axes[r][c]
            data = [good[(good["scenario"] == scenario) & (good["agent"] == a)][kpi]
                    .dropna().to_numpy(dtype=float) for a in agents]
            positions = np.arange(1, len(agents) + 1)
            shown = [(p, d) for p, d in zip(positions, data, strict=True) if len(d)]
            if shown:
                box = ax.boxplot([d for _, d in shown], positions=[p for p, _ in shown],
                                 widths=0.55, patch_artist=True, showfliers=False,
                                 medianprops={"color": "black"})
                for patch, (p, _) in zip(box["boxes"], shown, strict=True):
                    patch.set(facecolor=_colour(p - 1), alpha=0.35)
                for p, d in shown:
                    ax.scatter(p + jitter.uniform(-0.15, 0.15, len(d)), d, s=12,
                               color=_colour(p - 1), zorder=3)
            ax.set_xticks(positions, agents, fontsize=8)
            ax.grid(axis="y", alpha=0.3)
            if r == 0:
                ax.set_title(scenario, fontsize=10)
            if c == 0:
                ax.set_ylabel(title)
    fig.suptitle("Per-episode distributions (box: quartiles, dots: episodes)", fontsize=10)
    return _save(fig, path)


def _wrap(label: str, width: int = 18) -> str:
    if len(label) <= width:
        return label
    cut = label.rfind("[", 0, width + 1)
    cut = cut if cut > 0 else width
    return label[:cut] + "\n" + _wrap(label[cut:], width)
