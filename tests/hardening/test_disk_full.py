"""A disk that fills up while a batch or a run writes: one line, whole rows, nothing lost.

The disk is a real small tmpfs (mounted here when we may, else inside a user+mount
namespace reached through ``/proc/PID/root``; skipped, with the reason, where
neither works). A user policy fills it at the start of a chosen episode, so the
rows after it meet a full disk wherever the last page of ``episodes.csv`` ends.
"""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec

HERE = Path(__file__).resolve().parent
FILL = "python:guard_agents:FillDiskOnSeed"
SEEDS = list(range(16))
DISK_FULL = re.compile(r"^lanesim: error: (?P<path>\S+): disk full \(No space left on "
                       r"device; no part of a row was written; the (batch|run) stopped; "
                       r"(?P<rows>\d+) finished rows? kept; (?P<manifest>.*); free some "
                       r"space, then run the same command again: it resumes\)$")


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs; its path."""
    mount = tmp_path / "disk"
    mount.mkdir()
    size = "size=256k"
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", size, "tmpfs", str(mount)],
                             capture_output=True, text=True)
    if mounted.returncode == 0:
        yield mount
        subprocess.run(["umount", "-l", str(mount)], check=False)
        return
    try:  # no right to mount here: a mount namespace of our own holds it
        keeper = subprocess.Popen(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o {size} "
                                   f"tmpfs '{mount}' && echo ok && exec sleep 3600"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    except OSError as err:
        pytest.skip(f"no small tmpfs: mount said {mounted.stderr.strip()!r}, unshare: {err}")
    if keeper.stdout.readline().strip() != "ok":
        keeper.kill()
        pytest.skip(f"no small tmpfs: mount said {mounted.stderr.strip()!r}, unshare -rm said "
                    f"{keeper.communicate()[1].strip()!r}")
    yield Path(f"/proc/{keeper.pid}/root") / mount.relative_to("/")
    keeper.kill()
    keeper.wait()


@pytest.fixture
def filler(monkeypatch, small_disk) -> Path:
    """The disk's filler file; the fill policy importable here and in workers."""
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", str(HERE))
    monkeypatch.setenv("LANESIM_TEST_FILL", str(small_disk / "filler"))
    monkeypatch.setenv("LANESIM_TEST_SEED", "2")
    sys.modules.pop("guard_agents", None)
    return small_disk / "filler"


def _whole_rows(path: Path) -> list[list[str]]:
    """Every line of ``path`` a complete row (the file ends with a line end)."""
    from lanesim.env.episode import COLUMNS

    data = path.read_bytes()
    assert data.endswith(b"\r\n")
    rows = list(csv.reader(data.decode().splitlines()))
    assert rows[0] == COLUMNS
    assert all(len(r) == len(COLUMNS) for r in rows), [len(r) for r in rows]
    return rows[1:]


def _free(filler: Path) -> None:
    """Room again; the filler stays (empty), so the policy does not fill the disk anew."""
    filler.write_bytes(b"")


@pytest.mark.sumo
@pytest.mark.slow
def test_a_batch_on_a_disk_that_fills_up(tmp_path, run_cli, filler):
    out = filler.parent / "out"
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=[FILL],
                      seeds=SEEDS)
    result = run_cli("--quiet", "batch", spec, "--workers", "1", "--out", out)
    assert result.status == 2
    found = DISK_FULL.match(result.error_line())
    assert found, result.error_line()
    assert found["path"] == str(out / "episodes.csv")
    # Even the manifest found no room: the line says so; the old one is intact.
    assert found["manifest"].startswith("manifest.json could not be marked failed (disk full")
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"
    rows = _whole_rows(out / "episodes.csv")
    assert 3 <= len(rows) == int(found["rows"]) < len(SEEDS)  # seeds 0-2 fit, not all
    assert not [p.name for p in out.iterdir() if ".part" in p.name]

    _free(filler)
    again = run_cli("--quiet", "batch", spec, "--workers", "1", "--out", out)
    assert again.status == 0, again.err
    assert f"{len(rows)} done already" in again.out
    assert keys_of(read_rows(out)) == [("highway3/light", FILL, s, 0) for s in SEEDS]
    record = json.loads((out / "manifest.json").read_text())
    assert [r["status"] for r in record["runs"]] == ["interrupted", "complete"]


@pytest.mark.sumo
@pytest.mark.slow
def test_rows_on_a_full_disk_and_the_manifest_marked_failed(tmp_path, run_cli, filler):
    """episodes.csv on the small disk (a link to it), the rest of the folder elsewhere."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "episodes.csv").symlink_to(filler.parent / "episodes.csv")
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=[FILL],
                      seeds=SEEDS)
    result = run_cli("--quiet", "batch", spec, "--workers", "1", "--out", out)
    assert result.status == 2
    found = DISK_FULL.match(result.error_line())
    assert found and found["manifest"] == "manifest.json marked failed", result.error_line()
    record = json.loads((out / "manifest.json").read_text())
    assert record["status"] == "failed" and record["runs"][-1]["status"] == "failed"
    assert "disk full" in record["error"]
    rows = _whole_rows(out / "episodes.csv")
    assert len(rows) == int(found["rows"]) == record["runs"][-1]["ran"]
    # pandas and the report read exactly those rows (no half row counted).
    assert len(read_rows(out)) == len(rows)
    assert run_cli("report", out).status == 0
    summary = list(csv.DictReader((out / "summary.csv").open()))
    assert [int(s["episodes"]) for s in summary] == [len(rows)]

    _free(filler)
    assert run_cli("--quiet", "batch", spec, "--workers", "1", "--out", out).status == 0
    assert keys_of(read_rows(out)) == [("highway3/light", FILL, s, 0) for s in SEEDS]


@pytest.mark.sumo
@pytest.mark.slow
def test_a_run_on_a_disk_that_fills_up(tmp_path, run_cli, filler, monkeypatch):
    from tests.roads import short_highway3_scenario

    monkeypatch.setenv("LANESIM_TEST_SEED", "0")
    monkeypatch.setenv("LANESIM_TEST_EPISODE", "2")  # SUMO seed 2: the third episode
    scenario = short_highway3_scenario(tmp_path, 400, 10, 5)
    out = filler.parent / "run"
    result = run_cli("--quiet", "run", scenario, "--agent", FILL, "--episodes",
                     str(len(SEEDS)), "--out", out)
    assert result.status == 2
    found = DISK_FULL.match(result.error_line())
    assert found and found["path"] == str(out / "episodes.csv"), result.error_line()
    rows = _whole_rows(out / "episodes.csv")
    assert 3 <= len(rows) == int(found["rows"]) < len(SEEDS)

    _free(filler)
    again = run_cli("--quiet", "run", scenario, "--agent", FILL, "--episodes",
                    str(len(SEEDS)), "--out", out)
    assert again.status == 0, again.err
    assert f"skipping {len(rows)} episode(s)" in again.out
    assert sorted(read_rows(out)["episode"]) == list(range(len(SEEDS)))

