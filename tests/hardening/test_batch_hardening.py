"""Batches tried as an adversarial user would: hangs, signals, races, a changed model.

Real ``lanesim batch`` processes, real spawned workers (and real Ray for its
backend), real SUMO. Policies that hang come from ``stuck_agents``; each says
when it is stuck by a marker file, so the tests wait for events, not for time.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec
from tests.procs import alive, descendants

HERE = Path(__file__).resolve().parent
SLEEPER = "python:stuck_agents:SleepOnSeed"


@pytest.fixture
def stuck_on_path(monkeypatch, tmp_path) -> Path:
    """stuck_agents importable here and in workers; returns the marker folder."""
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", str(HERE))
    monkeypatch.setenv("LANESIM_TEST_MARKERS", str(markers))
    sys.modules.pop("stuck_agents", None)
    return markers


def _lanesim(*args) -> list[str]:
    return [sys.executable, "-m", "lanesim", "--quiet", *map(str, args)]


def _wait_for(condition, proc: subprocess.Popen | None = None, limit_s: float = 120) -> None:
    """Poll until ``condition()``; fail if ``proc`` ends first (a generous safety net only)."""
    deadline = time.monotonic() + limit_s
    while not condition():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the batch ended early: {proc.communicate()}")
        assert time.monotonic() < deadline, "the awaited event never came"
        time.sleep(0.05)


def _manifest(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())


# -- an episode that never ends is killed with its worker ---------------------------


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_stuck_episode_times_out_and_the_batch_goes_on(tmp_path, run_cli, stuck_on_path,
                                                         backend):
    spec = write_spec(tmp_path / "stuck.toml", scenarios=["highway3/light"],
                      agents=["sumo", SLEEPER], seeds=[0, 1])
    out = tmp_path / "out"
    # The limit covers env set-up too; 40 s leaves the normal tiny episodes room on a
    # busy machine, while the stuck one would never end.
    result = run_cli("batch", spec, "--backend", backend, "--workers", "2",
                     "--episode-timeout", "40", "--out", out)
    assert result.status == 1, result.err
    assert f"{SLEEPER} / seed 1 / episode 0: timed out after 40 s" in result.err
    rows = read_rows(out)
    assert keys_of(rows) == sorted(("highway3/light", a, s, 0) for a in ("sumo", SLEEPER)
                                   for s in (0, 1))
    errors = rows[rows["reason"] == "error"]
    assert list(zip(errors["agent"], errors["seed"], strict=True)) == [(SLEEPER, 1)]
    assert errors["message"].iloc[0].startswith("timed out after 40 s")
    # Not retried: a second try would hang the same way.
    assert (out / "errors.log").read_text().count("timed out") == 1
    assert len(list(stuck_on_path.iterdir())) == 1


def test_the_default_limit_is_generous():
    from lanesim.experiments.batch.spec import default_timeout_s

    short = {"episode": {"duration_s": 10}, "traffic": {"warmup_s": 10}}
    long = {"episode": {"duration_s": 120}, "traffic": {"warmup_s": 150}}
    assert default_timeout_s(short) == 400.0  # 20 × 20 s simulated
    assert default_timeout_s(long) == 5400.0
    assert default_timeout_s({"episode": {"duration_s": 1}, "traffic": {"warmup_s": 0}}) == 120


# -- SIGTERM is Ctrl-C; a SIGKILLed run is marked by the next one --------------------


@pytest.mark.slow
def test_sigterm_ends_workers_and_marks_the_manifest(tmp_path, stuck_on_path):
    spec = write_spec(tmp_path / "hang.toml", scenarios=["highway3/light"],
                      agents=["python:stuck_agents:SleepAlways"], seeds=[0, 1])
    out = tmp_path / "out"
    proc = subprocess.Popen(_lanesim("batch", spec, "--workers", "2", "--out", out),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: len(list(stuck_on_path.iterdir())) == 2, proc)
        family = descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "lanesim: interrupted"
    assert len(family) >= 2
    # No orphan survives (one may still be on its way out when the driver returns).
    _wait_for(lambda: not any(alive(pid) for pid in family), limit_s=30)
    record = _manifest(out)
    assert record["status"] == "interrupted" and record["runs"][-1]["status"] == "interrupted"


@pytest.mark.slow
def test_a_sigkilled_run_is_marked_interrupted_by_the_next(tmp_path, run_cli, stuck_on_path):
    spec = write_spec(tmp_path / "hang.toml", scenarios=["highway3/light"],
                      agents=["python:stuck_agents:SleepAlways"], seeds=[0])
    out = tmp_path / "out"
    proc = subprocess.Popen(_lanesim("batch", spec, "--workers", "1", "--out", out),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait_for(lambda: any(stuck_on_path.iterdir()), proc)
        workers = descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _manifest(out)["status"] == "running"  # what a SIGKILL leaves
    # The stuck worker does not outlive its driver (the kernel kills it with it).
    _wait_for(lambda: not any(alive(pid) for pid in workers), limit_s=30)
    other = write_spec(tmp_path / "other.toml", scenarios=["highway3/light"], agents=["sumo"],
                       seeds=[0])
    result = run_cli("batch", other, "--out", out)  # refused: another spec ...
    assert result.status == 2 and "holds another batch" in result.error_line()
    record = _manifest(out)  # ... but the dead run is on record as such
    assert record["status"] == "interrupted" and record["runs"][0]["status"] == "interrupted"


# -- the folder lock has no window -------------------------------------------------


@pytest.mark.slow
def test_eight_simultaneous_starts_into_a_new_folder_run_once(tmp_path, stuck_on_path,
                                                              monkeypatch):
    release = tmp_path / "release"
    monkeypatch.setenv("LANESIM_TEST_RELEASE", str(release))
    spec = write_spec(tmp_path / "race.toml", scenarios=["highway3/light"],
                      agents=["python:stuck_agents:WaitForRelease"], seeds=[0])
    out = tmp_path / "new" / "out"
    procs = [subprocess.Popen(_lanesim("batch", spec, "--workers", "1", "--out", out),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(8)]
    try:
        # The winner's episode waits for the release, so every other start meets its lock.
        _wait_for(lambda: sum(p.poll() is not None for p in procs) == 7, limit_s=300)
        release.touch()
        results = [(p.wait(120), *p.communicate()) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    statuses = sorted(status for status, _, _ in results)
    assert statuses == [0] + [2] * 7, results
    for status, _, err in results:
        if status == 2:
            assert "another lanesim batch is running into this folder" in err, err
    keys = keys_of(read_rows(out))
    assert keys == [("highway3/light", "python:stuck_agents:WaitForRelease", 0, 0)]
    assert len(_manifest(out)["runs"]) == 1


# -- `lanesim demo --out` never clears a folder the demo did not make --------------


def _foreign_folder(folder: Path, purpose: str | None) -> Path:
    folder.mkdir()
    record = {"lanesim_batch_manifest": 1, "spec": {"agents": ["mine"]}, "runs": []}
    if purpose:
        record["purpose"] = purpose
    (folder / "manifest.json").write_text(json.dumps(record))
    (folder / "episodes.csv").write_text("scenario,agent,seed,episode,reason\nx,mine,0,0,ok\n")
    (folder / "summary.csv").write_text("scenario,agent\nx,mine\n")
    return folder


@pytest.mark.sumo
def test_demo_refuses_a_users_batch_folder(tmp_path, run_cli):
    folder = _foreign_folder(tmp_path / "results", purpose=None)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    result = run_cli("--quiet", "demo", "--out", folder)
    assert result.status == 2
    assert "holds another batch" in result.error_line()
    after = {p.name: p.read_bytes() for p in folder.iterdir() if p.name != ".lanesim-batch.lock"}
    assert after == before


def test_a_folder_an_older_demo_made_starts_over(tmp_path):
    from lanesim.experiments.batch import resolve
    from lanesim.experiments.batch.run import FolderLock, check_folder

    folder = _foreign_folder(tmp_path / "demo", purpose="demo")
    (folder / "notes.txt").write_text("the user's own file\n")
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=[0])
    spec = resolve(spec, out=folder)
    with FolderLock(folder):
        assert check_folder(spec, force=False, purpose="demo") is None
    assert sorted(p.name for p in folder.iterdir()) == [".lanesim-batch.lock", "notes.txt"]


# -- a dqn:PATH whose file changed is another agent ---------------------------------


@pytest.mark.sumo
def test_resume_with_a_changed_checkpoint_is_refused(tmp_path, run_cli):
    import torch

    from lanesim.agents.dqn.checkpoint import BUNDLED_CHECKPOINT

    model = tmp_path / "model.pt"
    shutil.copyfile(BUNDLED_CHECKPOINT, model)
    agent = f"dqn:{model}"
    spec = write_spec(tmp_path / "dqn.toml", scenarios=["highway3/light"], agents=[agent],
                      seeds=[0])
    out = tmp_path / "out"
    assert run_cli("batch", spec, "--workers", "1", "--out", out).status == 0
    recorded = _manifest(out)["spec"]["agent_files"][agent]
    assert len(recorded) == 64
    assert "0 to run" in run_cli("batch", spec, "--out", out).out  # unchanged: resumes

    state = torch.load(model, map_location="cpu", weights_only=True)
    state["episode"] = int(state.get("episode", 0)) + 1  # same shapes, another file
    torch.save(state, model)
    result = run_cli("batch", spec, "--out", out)
    assert result.status == 2
    assert "agent_files" in result.error_line()
    assert len(read_rows(out)) == 1
