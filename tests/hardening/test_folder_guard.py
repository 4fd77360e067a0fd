"""One command writes into a folder at a time; a killed writer's leftovers are cleaned.

``run``/``eval`` take the same folder lock as ``batch`` (a ``flock`` the kernel
drops when the holder dies): simultaneous runs into one folder, or a run into a
folder a batch is running in, stop with one line instead of adding the same
episodes twice. Temporary parts of the atomic writer that a SIGKILL left behind
are removed by the next command into the folder — only names of our own pattern,
and never one a live writer still holds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec
from tests.roads import short_highway3_scenario

HERE = Path(__file__).resolve().parent
PAUSE = "python:guard_agents:PauseOnSeed"


@pytest.fixture
def guard_agents(monkeypatch, tmp_path) -> Path:
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", str(HERE))
    monkeypatch.setenv("LANESIM_TEST_MARKERS", str(markers))
    monkeypatch.setenv("LANESIM_TEST_RELEASE", str(tmp_path / "release"))
    monkeypatch.setenv("LANESIM_TEST_SEED", "0")
    monkeypatch.setenv("LANESIM_TEST_EPISODE", "0")
    sys.modules.pop("guard_agents", None)
    return markers


def _lanesim(*args) -> list[str]:
    return [sys.executable, "-m", "lanesim", "--quiet", *map(str, args)]


def _wait_for(condition, limit_s: float = 240) -> None:
    deadline = time.monotonic() + limit_s
    while not condition():
        assert time.monotonic() < deadline, "the awaited event never came"
        time.sleep(0.05)


# -- 4. run / eval lock their folder ------------------------------------------------


@pytest.mark.sumo
@pytest.mark.slow
def test_four_simultaneous_runs_into_one_folder_run_once(tmp_path, guard_agents):
    scenario = short_highway3_scenario(tmp_path, 400, 10, 8)
    out = tmp_path / "r"
    procs = [subprocess.Popen(_lanesim("run", scenario, "--agent", PAUSE, "--episodes", "2",
                                       "--out", out),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(4)]
    try:
        # The winner's first episode waits for the release: every other start meets the lock.
        _wait_for(lambda: sum(p.poll() is not None for p in procs) == 3)
        (tmp_path / "release").touch()
        results = [(p.wait(120), *p.communicate()) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    assert sorted(status for status, _, _ in results) == [0, 2, 2, 2], results
    winner = next(p.pid for p, (status, _, _) in zip(procs, results, strict=True)
                  if status == 0)
    for status, _, err in results:
        if status == 2:
            (line,) = err.strip().splitlines()
            assert line == (f"lanesim: error: {out}: another lanesim run is running into this "
                            f"folder (pid {winner}) (wait for it to finish, or use another "
                            "--out)")
    assert keys_of(read_rows(out)) == [("short", PAUSE, 0, 0), ("short", PAUSE, 0, 1)]


@pytest.mark.sumo
@pytest.mark.slow
def test_run_into_a_folder_a_batch_is_running_in_is_refused(tmp_path, run_cli, guard_agents):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=[PAUSE],
                      seeds=[0])
    out = tmp_path / "out"
    batch = subprocess.Popen(_lanesim("batch", spec, "--workers", "1", "--out", out),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: any(guard_agents.iterdir()) or batch.poll() is not None)
        scenario = short_highway3_scenario(tmp_path, 400, 10, 8)
        during = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--out", out)
        (tmp_path / "release").touch()
        _, err = batch.communicate(timeout=120)
    finally:
        if batch.poll() is None:
            batch.kill()
    assert during.status == 2
    assert during.error_line().startswith(f"lanesim: error: {out}: another lanesim batch is "
                                          f"running into this folder (pid {batch.pid})")
    assert batch.returncode == 0, err
    assert keys_of(read_rows(out)) == [("highway3/light", PAUSE, 0, 0)]
    # Once the batch is done the folder is still its own: run's rows would join its report.
    after = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--out", out)
    assert after.status == 2 and "the folder holds a batch" in after.error_line()
    assert len(read_rows(out)) == 1


# -- 7. temporary parts a SIGKILL left behind ---------------------------------------

WRITER = """
import sys, time
from pathlib import Path
from lanesim.core.atomic import atomic_open
with atomic_open(Path(sys.argv[1]) / "manifest.json") as f:
    f.write('{"half": ')
    f.flush()
    print("writing", flush=True)
    time.sleep(600)
"""


def _writer(folder: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(folder)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    return proc


def _parts(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if ".part" in p.name}


def test_only_parts_of_killed_writers_are_removed(tmp_path):
    from lanesim.core.atomic import remove_stale_parts

    killed = _writer(tmp_path)
    killed.send_signal(signal.SIGKILL)
    killed.wait(30)
    (left,) = _parts(tmp_path)
    live = _writer(tmp_path)
    try:
        (held,) = _parts(tmp_path) - {left}
        foreign = [".manifest.json.mine.part.json", ".summary.csv.abcd1234.part.csv",
                   "manifest.json.abcd1234.part.json"]
        for name in foreign:
            (tmp_path / name).write_text("the user's\n")
        removed = remove_stale_parts(tmp_path, ["manifest.json"])
        assert [p.name for p in removed] == [left]
        assert _parts(tmp_path) == {held, *foreign}
    finally:
        live.kill()
        live.wait(30)


@pytest.mark.sumo
def test_the_next_run_into_the_folder_removes_a_killed_writers_part(tmp_path, run_cli):
    out = tmp_path / "out"
    out.mkdir()
    killed = _writer(out)
    os.kill(killed.pid, signal.SIGKILL)
    killed.wait(30)
    assert len(_parts(out)) == 1
    scenario = short_highway3_scenario(tmp_path, 400, 10, 8)
    assert run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--out",
                   out).status == 0
    assert _parts(out) == set()
    assert sorted(p.name for p in out.iterdir()) == [".lanesim-batch.lock", "episodes.csv",
                                                     "manifest.json"]
