"""The report's plots: a KPI bars title that fits its figure, and the PNG it ends up in."""

from __future__ import annotations

import cv2
import pandas as pd

from lanesim.experiments.report.plots import (
    BAR_KPIS,
    TITLE_CHARS_PER_INCH,
    kpi_bars_title,
    plot_kpi_bars,
)


def test_a_long_agent_name_wraps_the_title_instead_of_running_off_the_figure():
    counts = "dqn 160, dqn:runs/bundled_group/checkpoint.pt 160, sumo 160, keep_lane 160"
    title = kpi_bars_title(counts, 11.0)
    lines = title.splitlines()
    assert len(lines) >= 2
    assert all(len(line) <= 11 * TITLE_CHARS_PER_INCH for line in lines)
    assert " ".join(lines) == ("KPI means with 95 % confidence intervals (Student t); "
                               f"episodes per bar (fewest): {counts}")
    assert "\n" not in kpi_bars_title("sumo 5", 20.0)  # a short one stays on one line


def test_kpi_bars_with_long_agent_names_write_a_png(tmp_path):
    agents = ["dqn", "dqn:runs/bundled_group/checkpoint.pt", "sumo", "keep_lane"]
    rows = []
    for i, agent in enumerate(agents):
        row = {"scenario": "highway3/together4", "agent": agent, "episodes": 160}
        for kpi, _ in BAR_KPIS:
            row[f"{kpi}_mean"], row[f"{kpi}_ci95_high"] = 10.0 + i, 11.0 + i
        rows.append(row)
    path = plot_kpi_bars(pd.DataFrame(rows), tmp_path / "kpi_bars.png")
    image = cv2.imread(str(path))
    assert image is not None and image.shape[1] >= 1000
