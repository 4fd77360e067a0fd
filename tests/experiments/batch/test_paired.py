"""Paired comparisons against hand-computed values, on small hand-written episodes.csv files.

The files have the real column set (``lanesim.env.episode.COLUMNS``) and are read by
the report's own reader; only the KPIs a test needs are filled in.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pandas as pd
import pytest

from lanesim.env.episode import COLUMNS
from lanesim.experiments.report.paired import compare_paired, paired_notes, paired_table_rows
from lanesim.experiments.report.summary import read_episodes, summarise

T975_4 = 2.77644511  # t(0.975, 4), published tables
BASELINE_KMH = [80.0, 90.0, 100.0, 85.0, 95.0]
GAIN_KMH = [2.0, 2.5, 1.5, 2.2, 1.8]  # the agent's speed minus the baseline's, seed by seed


def write_episodes(path: Path, rows: list[dict]) -> pd.DataFrame:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({"scenario": "road", "episode": 0, "reason": "timeout",
                             "collisions": 0, **row})
    return read_episodes(path)


def row(agent: str, seed: int, kmh: float, **kpis) -> dict:
    return {"agent": agent, "seed": seed, "avg_speed_kmh": kmh, **kpis}


def one(paired: pd.DataFrame, agent: str, scenario: str = "road") -> pd.Series:
    found = paired[(paired["agent"] == agent) & (paired["scenario"] == scenario)]
    assert len(found) == 1
    return found.iloc[0]


@pytest.fixture
def faster(tmp_path) -> pd.DataFrame:
    """An agent 1.5–2.5 km/h faster than the baseline on every seed of a wide spread."""
    rows = [row("sumo", seed, kmh) for seed, kmh in enumerate(BASELINE_KMH)]
    rows += [row("dqn", seed, kmh + gain)
             for seed, (kmh, gain) in enumerate(zip(BASELINE_KMH, GAIN_KMH, strict=True))]
    return write_episodes(tmp_path / "episodes.csv", rows)


def test_paired_interval_separates_what_unpaired_intervals_do_not(faster):
    # Unpaired (summary.csv): dqn 92.0 ± 9.55 km/h, sumo 90.0 ± 9.82 — they overlap.
    summary = summarise(faster).set_index("agent")
    dqn, sumo = summary.loc["dqn"], summary.loc["sumo"]
    assert dqn["avg_speed_kmh_mean"] == pytest.approx(92.0)
    assert sumo["avg_speed_kmh_mean"] == pytest.approx(90.0)
    assert dqn["avg_speed_kmh_ci95_low"] < sumo["avg_speed_kmh_ci95_high"]
    assert sumo["avg_speed_kmh_ci95_low"] < dqn["avg_speed_kmh_ci95_high"]

    # Paired, by hand: d = 2.0, 2.5, 1.5, 2.2, 1.8; mean 2.0; deviations 0, 0.5, −0.5,
    # 0.2, −0.2, so s_d² = 0.58 / 4 = 0.145; half-width = t(0.975, 4) · √0.145 / √5.
    p = one(compare_paired(faster, "sumo"), "dqn")
    half = T975_4 * math.sqrt(0.145) / math.sqrt(5)
    assert half == pytest.approx(0.4728116, abs=1e-7)
    assert (p["pairs"], p["unpaired_agent"], p["unpaired_baseline"]) == (5, 0, 0)
    assert p["avg_speed_kmh_diff_pairs"] == 5
    assert p["avg_speed_kmh_diff_mean"] == pytest.approx(2.0, abs=1e-12)
    assert p["avg_speed_kmh_diff_ci95_low"] == pytest.approx(2.0 - half, abs=1e-7)
    assert p["avg_speed_kmh_diff_ci95_high"] == pytest.approx(2.0 + half, abs=1e-7)
    assert p["avg_speed_kmh_diff_ci95_low"] > 0  # the paired interval is clear of 0

    # Ratios, by hand: 82/80, 92.5/90, 101.5/100, 87.2/85, 96.8/95.
    ratios = [1.025, 1.0277778, 1.015, 1.0258824, 1.0189474]
    mean = sum(ratios) / 5
    s = math.sqrt(sum((r - mean) ** 2 for r in ratios) / 4)
    assert mean == pytest.approx(1.0225215, abs=1e-7)
    assert p["avg_speed_kmh_ratio_pairs"] == 5
    assert p["avg_speed_kmh_ratio_mean"] == pytest.approx(mean, abs=1e-7)
    assert p["avg_speed_kmh_ratio_ci95_low"] == pytest.approx(mean - T975_4 * s / math.sqrt(5),
                                                              abs=1e-7)
    assert p["avg_speed_kmh_ratio_ci95_high"] == pytest.approx(mean + T975_4 * s / math.sqrt(5),
                                                               abs=1e-7)
    assert p["avg_speed_kmh_ratio_ci95_low"] > 1.0

    # The baseline's own row: its collision rate, nothing paired.
    base = one(compare_paired(faster, "sumo"), "sumo")
    assert base["episodes"] == 5 and base["collision_episodes"] == 0
    assert pd.isna(base["pairs"]) and pd.isna(base["avg_speed_kmh_diff_mean"])


def test_missing_and_failed_seeds_are_left_out_and_counted(tmp_path):
    rows = [row("sumo", seed, kmh) for seed, kmh in enumerate(BASELINE_KMH)]  # seeds 0–4
    rows += [row("dqn", 0, 82.0), row("dqn", 1, 93.0), row("dqn", 2, 99.0),
             {"agent": "dqn", "seed": 3, "reason": "error", "message": "boom", "collisions": ""},
             row("dqn", 7, 50.0)]  # seed 4 missing, seed 7 has no baseline
    p = one(compare_paired(write_episodes(tmp_path / "e.csv", rows), "sumo"), "dqn")
    # Pairs: seeds 0, 1, 2; d = 2, 3, −1: mean 4/3, s² = ((2/3)² + (5/3)² + (7/3)²) / 2 = 13/3.
    assert (p["pairs"], p["unpaired_agent"], p["unpaired_baseline"]) == (3, 1, 2)
    assert p["episodes"] == 4  # the error row is not an episode
    half = 4.30265273 * math.sqrt(13 / 3) / math.sqrt(3)
    assert p["avg_speed_kmh_diff_mean"] == pytest.approx(4 / 3, abs=1e-12)
    assert p["avg_speed_kmh_diff_ci95_high"] == pytest.approx(4 / 3 + half, abs=1e-6)
    notes = paired_notes(compare_paired(write_episodes(tmp_path / "e.csv", rows), "sumo"))
    assert any("road / dqn: 1 of its episodes and 2 of the baseline's" in n for n in notes)
    assert any("fewer than 5 pairs" in n and "road / dqn (pairs = 3)" in n for n in notes)


def test_ratio_skips_a_zero_baseline_and_empty_values_skip_the_pair(tmp_path):
    rows = [row("sumo", 0, 90.0, overtakes=0, min_ttc_s=4.0),
            row("sumo", 1, 90.0, overtakes=2, min_ttc_s=""),
            row("sumo", 2, 90.0, overtakes=4, min_ttc_s=3.0),
            row("dqn", 0, 90.0, overtakes=3, min_ttc_s=5.0),
            row("dqn", 1, 90.0, overtakes=3, min_ttc_s=2.0),
            row("dqn", 2, 90.0, overtakes=6, min_ttc_s=2.0)]
    p = one(compare_paired(write_episodes(tmp_path / "e.csv", rows), "sumo"), "dqn")
    # Differences 3, 1, 2 over all 3 pairs; ratios 3/2 and 6/4 only (baseline 0 on seed 0).
    assert (p["overtakes_diff_pairs"], p["overtakes_diff_mean"]) == (3, pytest.approx(2.0))
    assert (p["overtakes_ratio_pairs"], p["overtakes_ratio_mean"]) == (2, pytest.approx(1.5))
    assert p["overtakes_ratio_ci95_low"] == pytest.approx(1.5)  # no spread: a point
    # min TTC: seed 1 has no baseline value, so 2 pairs: d = 1, −1.
    assert (p["min_ttc_s_diff_pairs"], p["min_ttc_s_diff_mean"]) == (2, pytest.approx(0.0))
    assert p["min_ttc_s_diff_ci95_high"] == pytest.approx(12.7062047 * math.sqrt(2) / 2**0.5,
                                                          abs=1e-6)


def test_collision_rate_with_wilson_interval_for_every_agent(tmp_path):
    rows = [row("sumo", s, 90.0) for s in range(5)]
    rows += [row("dqn", s, 95.0, collisions=c) for s, c in enumerate([0, 1, 2, 0, 0])]
    paired = compare_paired(write_episodes(tmp_path / "e.csv", rows), "sumo")
    p = one(paired, "dqn")
    # 2 of 5 episodes with a collision (one had two): Wilson by hand in test_stats.py.
    assert (p["collision_episodes"], p["episodes"], p["collision_rate"]) == (2, 5, 0.4)
    assert p["collision_rate_wilson95_low"] == pytest.approx(0.1176208, abs=1e-7)
    assert p["collision_rate_wilson95_high"] == pytest.approx(0.7692757, abs=1e-7)
    base = one(paired, "sumo")
    assert base["collision_rate_wilson95_high"] == pytest.approx(0.4344825, abs=1e-7)  # 0/5
    rows_out, columns = paired_table_rows(paired)
    assert columns[:3] == ["scenario", "agent", "pairs"] and "speed ratio" in columns
    by_agent = {r["agent"]: r for r in rows_out}
    assert by_agent["dqn"]["collision episodes"] == "2/5 (11.8–76.9 %)"
    assert by_agent["dqn"]["speed ratio"] == "1.056 ± 0.000"  # the same gain on every seed
    assert by_agent["dqn"]["speed Δ km/h"] == "+5.0 ± 0.0"
    assert by_agent["sumo"]["pairs"] == "baseline" and by_agent["sumo"]["speed ratio"] == "-"


def test_pairs_stay_within_their_scenario(tmp_path):
    rows = [row("sumo", 0, 80.0, scenario="a"), row("dqn", 0, 90.0, scenario="a"),
            row("sumo", 0, 50.0, scenario="b"), row("dqn", 0, 55.0, scenario="b"),
            row("dqn", 1, 70.0, scenario="c")]  # no baseline in scenario c
    paired = compare_paired(write_episodes(tmp_path / "e.csv", rows), "sumo")
    assert one(paired, "dqn", "a")["avg_speed_kmh_diff_mean"] == pytest.approx(10.0)
    assert one(paired, "dqn", "b")["avg_speed_kmh_ratio_mean"] == pytest.approx(1.1)
    c = one(paired, "dqn", "c")
    assert (c["pairs"], c["unpaired_agent"], c["unpaired_baseline"]) == (0, 1, 0)
    assert pd.isna(c["avg_speed_kmh_diff_mean"])
    printed = {(r["scenario"], r["agent"]): r for r in paired_table_rows(paired)[0]}
    assert printed[("a", "dqn")]["speed Δ km/h"] == "+10.0"  # one pair: no ±
    assert printed[("c", "dqn")]["speed ratio"] == "-"
    notes = paired_notes(paired)
    assert any("c / dqn: 1 of its episodes and 0 of the baseline's" in n for n in notes)
