"""``lanesim report DIR --baseline AGENT`` and a batch spec's ``baseline`` on the shared
small real batch: paired.csv against the rows by hand, the printed table, one-line errors."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from tests.experiments.batch.batch_helpers import SMALL, read_rows, write_spec

T975_2 = 4.30265273  # t(0.975, 2): the small batch has 3 seeds


def test_report_with_baseline_writes_paired_csv_and_prints_it(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    summary_before = (folder / "summary.csv").read_text()
    result = run_cli("report", folder, "--baseline", "sumo", "--markdown")
    assert result.status == 0, result.err
    assert (folder / "summary.csv").read_text() == summary_before  # unchanged
    assert "paired.csv" in result.err

    paired = pd.read_csv(folder / "paired.csv")
    assert list(zip(paired["scenario"], paired["agent"], strict=True)) == [
        (s, a) for s in SMALL["scenarios"] for a in SMALL["agents"]]
    assert (paired["baseline"] == "sumo").all()
    rows = read_rows(folder)
    for scenario in SMALL["scenarios"]:
        mine = rows[(rows["scenario"] == scenario) & (rows["agent"] == "random")]
        base = rows[(rows["scenario"] == scenario) & (rows["agent"] == "sumo")]
        both = mine.merge(base, on=["seed", "episode"], suffixes=("", "_b"))
        assert len(both) == 3
        d = (both["avg_speed_kmh"] - both["avg_speed_kmh_b"]).to_numpy()
        half = T975_2 * np.std(d, ddof=1) / math.sqrt(3)
        r = (both["avg_speed_kmh"] / both["avg_speed_kmh_b"]).to_numpy()
        p = paired[(paired["scenario"] == scenario) & (paired["agent"] == "random")].iloc[0]
        assert p["pairs"] == 3 and p["unpaired_agent"] == 0 and p["unpaired_baseline"] == 0
        np.testing.assert_allclose(
            [p["avg_speed_kmh_diff_mean"], p["avg_speed_kmh_diff_ci95_low"],
             p["avg_speed_kmh_diff_ci95_high"], p["avg_speed_kmh_ratio_mean"]],
            [d.mean(), d.mean() - half, d.mean() + half, r.mean()], rtol=1e-8)
        hits = int((mine["collisions"] >= 1).sum())
        assert p["collision_episodes"] == hits and p["episodes"] == 3
        b = paired[(paired["scenario"] == scenario) & (paired["agent"] == "sumo")].iloc[0]
        assert pd.isna(b["pairs"]) and b["episodes"] == 3

    tables = [line for line in result.out.splitlines() if line.startswith("| scenario")]
    assert len(tables) == 2  # the summary, then the paired table
    assert tables[1].startswith("| scenario | agent | pairs | speed ratio | speed Δ km/h |")
    assert tables[1].endswith("| collision episodes |")
    assert "| highway3/dense | sumo | baseline |" in result.out
    assert "| highway3/dense | random | 3 | " in result.out
    assert "paired 95 % Student-t interval" in result.out and "Wilson" in result.out
    assert "fewer than 5 pairs" in result.out


def test_report_without_baseline_is_unchanged(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    result = run_cli("report", folder)
    assert result.status == 0 and "speed ratio" not in result.out
    assert not (folder / "paired.csv").exists()


def test_baseline_not_in_the_folder_is_one_line(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    result = run_cli("report", folder, "--baseline", "keep_lane")
    assert result.status == 2
    line = result.error_line()
    assert "episodes.csv: no episodes of the baseline agent 'keep_lane'" in line
    assert "(agents here: random, sumo)" in line
    assert {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()} == before


def test_batch_spec_baseline_prints_the_paired_table(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    # The baseline only changes the report: the folder's batch resumes with it.
    spec = write_spec(tmp_path / "with_baseline.toml", **SMALL, baseline="sumo")
    result = run_cli("--quiet", "batch", spec, "--out", folder)
    assert result.status == 0, result.err
    assert "12 done already, 0 to run" in result.out
    assert "speed ratio" in result.out and "paired with 'sumo'" in result.out
    assert "paired.csv" in result.out
    assert (folder / "paired.csv").is_file()


def test_batch_baseline_that_is_not_an_agent_is_one_line(tmp_path, run_cli):
    spec = write_spec(tmp_path / "bad.toml", **SMALL, baseline="keep_lane")
    result = run_cli("batch", spec, "--out", tmp_path / "out")
    assert result.status == 2
    line = result.error_line()
    assert f"{spec}: baseline 'keep_lane' is not one of the agents (sumo, random)" in line
    assert "(name one of them, or add it to 'agents')" in line
    assert not (tmp_path / "out").exists()
    # --agents without the spec's baseline, and --baseline naming no agent, likewise.
    good = write_spec(tmp_path / "good.toml", **SMALL, baseline="sumo")
    result = run_cli("batch", good, "--agents", "random", "--out", tmp_path / "out")
    assert result.status == 2 and "baseline 'sumo' is not one of the agents (random)" in \
        result.error_line()
    result = run_cli("batch", good, "--baseline", "dqn", "--out", tmp_path / "out")
    assert result.status == 2 and "baseline 'dqn' is not one of the agents" in \
        result.error_line()
    assert not (tmp_path / "out").exists()
