"""A small real batch (local backend, 2 spawned workers): rows, summary, report, manifest."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from lanesim.env.episode import COLUMNS
from lanesim.experiments.report.summary import SUMMARY_KPIS
from tests.experiments.batch.batch_helpers import SMALL, keys_of, read_rows, write_spec

# t(0.975, n − 1) for the group sizes these tests make (published tables).
T975 = {1: 12.7062047, 2: 4.30265273, 3: 3.18244631, 5: 2.57058184}
PNG = b"\x89PNG\r\n\x1a\n"


def test_every_row_once_with_the_kpi_columns(small_batch):
    rows = read_rows(small_batch.out)
    assert list(rows.columns) == COLUMNS
    expected = sorted((s, a, seed, 0) for s in SMALL["scenarios"] for a in SMALL["agents"]
                      for seed in SMALL["seeds"])
    assert keys_of(rows) == expected
    assert set(rows["reason"]) <= {"timeout", "arrived", "collision", "teleport"}
    assert (rows["sim_time_s"] > 0).all()


def test_summary_equals_a_pandas_groupby_of_episodes(small_batch):
    episodes = read_rows(small_batch.out)
    summary = pd.read_csv(small_batch.out / "summary.csv").set_index(["scenario", "agent"])
    good = episodes[episodes["reason"] != "error"]
    groups = good.groupby(["scenario", "agent"])
    assert set(summary.index) == set(groups.groups)
    assert (summary["episodes"] == groups.size().reindex(summary.index)).all()
    for kpi in SUMMARY_KPIS:
        n = groups[kpi].count().reindex(summary.index)
        mean = groups[kpi].mean().reindex(summary.index)
        std = groups[kpi].std().reindex(summary.index)
        half = pd.Series([T975[k - 1] if k > 1 else math.nan for k in n], index=n.index) \
            * std / np.sqrt(n)
        assert (summary[f"{kpi}_n"] == n).all(), kpi
        for column, want in ((f"{kpi}_mean", mean), (f"{kpi}_std", std),
                             (f"{kpi}_ci95_low", mean - half), (f"{kpi}_ci95_high", mean + half)):
            # The CI bounds carry the 9-digit table's rounding; mean and std are exact.
            rtol = 2e-8 if "ci95" in column else 1e-12
            np.testing.assert_allclose(summary[column], want, rtol=rtol, err_msg=column)
    # The spec's order: scenarios as listed, agents as listed.
    assert list(summary.index) == [(s, a) for s in SMALL["scenarios"] for a in SMALL["agents"]]


def test_plots_are_pngs(small_batch):
    for name in ("kpi_bars.png", "distributions.png"):
        data = (small_batch.out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name


def test_manifest_records_the_spec_versions_and_workers(small_batch):
    record = json.loads((small_batch.out / "manifest.json").read_text())
    assert record["status"] == "complete"
    assert record["backend"] == "local" and record["runs"][-1]["workers"] == 2
    assert record["versions"]["sumo"] == "1.28.0"
    assert {"lanesim", "python", "packages"} <= set(record["versions"])
    assert record["spec"]["seeds"] == SMALL["seeds"]
    assert [s["label"] for s in record["spec"]["scenarios"]] == SMALL["scenarios"]
    assert record["started"] <= record["finished"]
    assert "git" in record
    assert not list(small_batch.out.glob(".*part*"))  # no temporary file left behind


def test_report_rebuilds_and_prints_markdown(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    before = (folder / "summary.csv").read_text()
    for name in ("summary.csv", "kpi_bars.png", "distributions.png"):
        (folder / name).unlink()
    result = run_cli("report", folder, "--markdown")
    assert result.status == 0, result.err
    lines = [line for line in result.out.strip().splitlines() if line.startswith("|")]
    assert lines[0].startswith("| scenario | agent | n | errors | speed km/h |")
    assert "| lane changes/km | collisions/episode | min TTC s |" in lines[0]  # README's
    assert "95 % Student-t confidence interval" in result.out  # what ± is
    assert "warning: fewer than 5 episodes" in result.out  # n = 3 here
    assert set(lines[1]) <= set("|-: ")
    assert len(lines) == 2 + len(SMALL["scenarios"]) * len(SMALL["agents"])
    assert lines[2].startswith("| highway3/dense | sumo | 3 | 0 | ") and " ± " in lines[2]
    assert (folder / "summary.csv").read_text() == before
    assert (folder / "kpi_bars.png").read_bytes().startswith(PNG)
    plain = run_cli("report", folder)
    assert plain.status == 0 and "speed km/h" in plain.out and "|" not in plain.out


def test_report_of_a_folder_without_episodes(tmp_path, run_cli):
    result = run_cli("report", tmp_path)
    assert result.status == 2 and "no episodes.csv here" in result.error_line()


def test_rerun_resumes_without_running_anything(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    before = (folder / "episodes.csv").read_bytes()
    result = run_cli("--quiet", "batch", small_batch.spec, "--out", folder)
    assert result.status == 0, result.err
    assert "12 done already, 0 to run" in result.out
    assert (folder / "episodes.csv").read_bytes() == before
    assert len(json.loads((folder / "manifest.json").read_text())["runs"]) == 2


def test_other_spec_refused_unless_forced(small_batch, tmp_path, run_cli):
    folder = small_batch.copy_to(tmp_path / "copy")
    before = (folder / "episodes.csv").read_bytes()
    result = run_cli("--quiet", "batch", small_batch.spec, "--out", folder, "--seeds", "0-3")
    assert result.status == 2
    line = result.error_line()
    assert "manifest.json: the folder holds another batch (seeds" in line and "--force" in line
    assert (folder / "episodes.csv").read_bytes() == before
    # A changed scenario setting is another batch too.
    other = write_spec(tmp_path / "other.toml", **SMALL,
                       overrides={"episode": {"duration_s": 12}, "traffic": {"warmup_s": 10},
                                  "observation": {"image": False, "sensor": False}})
    result = run_cli("--quiet", "batch", other, "--out", folder)
    assert result.status == 2 and "episode.duration_s: 10 in the folder, 12 in the spec" in \
        result.error_line()

    result = run_cli("--quiet", "batch", small_batch.spec, "--out", folder, "--seeds", "0-3",
                     "--force")
    assert result.status == 0, result.err
    assert "12 done already, 4 to run" in result.out
    rows = read_rows(folder)
    assert len(rows) == 16 and len(set(keys_of(rows))) == 16
    record = json.loads((folder / "manifest.json").read_text())
    assert record["spec"]["seeds"] == [0, 1, 2, 3]
    assert record["replaced_specs"][0]["seeds"] == [0, 1, 2]


def test_folder_of_unknown_rows_is_refused(tmp_path, run_cli, small_batch):
    folder = tmp_path / "loose"
    folder.mkdir()
    (folder / "episodes.csv").write_text("scenario,agent,seed,episode\n")
    result = run_cli("batch", small_batch.spec, "--out", folder)
    assert result.status == 2 and "no manifest.json" in result.error_line()


@pytest.mark.parametrize("tail", [b"highway3/dense,sumo,9,0,28.4", b"scen"])
def test_half_written_last_line_is_repaired(tmp_path, tail):
    from lanesim.env.episode import COLUMNS
    from lanesim.experiments.episode_log import EpisodeLog

    path = tmp_path / "episodes.csv"
    row = dict.fromkeys(COLUMNS, "") | {"scenario": "highway3/dense", "agent": "sumo",
                                         "seed": "1", "episode": "0", "reason": "timeout"}
    path.write_bytes(f"{','.join(COLUMNS)}\n{','.join(row.values())}\n".encode() + tail)
    log = EpisodeLog(path)
    assert log.repair() == len(tail)
    assert log.done_keys() == {("highway3/dense", "sumo", 1, 0)}
    assert log.repair() == 0


def test_one_batch_at_a_time_per_folder(small_batch, tmp_path, run_cli):
    from lanesim.experiments.batch.run import FolderLock

    folder = small_batch.copy_to(tmp_path / "copy")
    with FolderLock(folder):  # as a batch running in another process would hold it
        result = run_cli("batch", small_batch.spec, "--out", folder)
    assert result.status == 2
    assert "another lanesim batch is running into this folder" in result.error_line()
    assert run_cli("--quiet", "batch", small_batch.spec, "--out", folder).status == 0
