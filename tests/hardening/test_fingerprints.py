"""The files rows are read from, fingerprinted: a changed one is never mixed in.

A checkpoint retrained to the same path, a network edited in place: each is a real
file changed under a real ``lanesim batch`` / ``run`` / ``eval`` (real SUMO, real
worker processes). The manifest records every input's sha256; a resume with a
changed one is refused, and one that changes mid-run stops the run before the next
row, the rows so far kept and the manifest marked ``failed``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec

HERE = Path(__file__).resolve().parent
PAUSE = "python:guard_agents:PauseOnSeed"


@pytest.fixture
def guard_agents(monkeypatch, tmp_path) -> Path:
    """guard_agents importable here and in workers; returns the marker folder."""
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", str(HERE))
    monkeypatch.setenv("LANESIM_TEST_MARKERS", str(markers))
    monkeypatch.setenv("LANESIM_TEST_RELEASE", str(tmp_path / "release"))
    sys.modules.pop("guard_agents", None)
    return markers


def _lanesim(*args) -> list[str]:
    return [sys.executable, "-m", "lanesim", "--quiet", *map(str, args)]


def _wait_for(condition, proc: subprocess.Popen, limit_s: float = 180) -> None:
    deadline = time.monotonic() + limit_s
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"it ended early: {proc.communicate()}")
        assert time.monotonic() < deadline, "the awaited event never came"
        time.sleep(0.05)


def _manifest(out: Path) -> dict:
    return json.loads((out / "manifest.json").read_text())


def _retrain(model: Path) -> None:
    """Another model at the same path, written atomically as training writes it."""
    import torch

    state = torch.load(model, map_location="cpu", weights_only=True)
    state["episode"] = int(state.get("episode", 0)) + 1
    fresh = model.with_name(model.name + ".new")
    torch.save(state, fresh)
    os.replace(fresh, model)


@pytest.fixture
def model(tmp_path) -> Path:
    from lanesim.agents.dqn.checkpoint import BUNDLED_CHECKPOINT

    path = tmp_path / "model.pt"
    shutil.copyfile(BUNDLED_CHECKPOINT, path)
    return path


def _scenario_with_own_network(folder: Path) -> Path:
    """A short highway3 scenario whose network is a file of its own (speeds 36.1 m/s)."""
    from lanesim.core.bundled import bundled_net_path

    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(bundled_net_path("highway3"), folder / "road.net.xml")
    path = folder / "road.toml"
    path.write_text('[network]\npath = "road.net.xml"\n[traffic]\ndensity_veh_h_lane = 400\n'
                    'warmup_s = 10\n[episode]\nduration_s = 8\n'
                    '[observation]\nimage = false\nsensor = false\n')
    return path


def _slow_down(network: Path) -> None:
    """The issue's edit: the speed limit 36.1 → 15 m/s, in place."""
    text = network.read_text()
    assert 'speed="36.10"' in text
    network.write_text(text.replace('speed="36.10"', 'speed="15.00"'))


# -- 1. a checkpoint replaced while a batch runs ------------------------------------


@pytest.mark.sumo
@pytest.mark.slow
def test_a_checkpoint_replaced_mid_batch_stops_it_before_the_next_row(tmp_path, model,
                                                                       guard_agents):
    agent = f"dqn:{model}"
    entries = [{"name": "highway3/light", "label": label} for label in ("a", "b")]
    # One worker runs, in order: a/dqn, a/pause (waits: the model is replaced), b/dqn ...
    spec = write_spec(tmp_path / "spec.toml", scenarios=entries, agents=[agent, PAUSE],
                      seeds=[1])
    out = tmp_path / "out"
    proc = subprocess.Popen(_lanesim("batch", spec, "--workers", "1", "--out", out),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: any(guard_agents.iterdir()), proc)
        recorded = _manifest(out)["inputs"][f"checkpoint of {agent}"]["sha256"]
        _retrain(model)
        (tmp_path / "release").touch()
        _, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"lanesim: error: {model}: the checkpoint of {agent} changed "
                               f"(sha256 {recorded[:12]}… before")
    assert "while the batch ran" in lines[0] and "1 finished row kept" in lines[0]
    assert "manifest.json marked failed" in lines[0]
    # Only the row finished before the change; none from the new model under the old name.
    assert keys_of(read_rows(out)) == [("a", agent, 1, 0)]
    record = _manifest(out)
    assert record["status"] == "failed" and record["runs"][-1]["status"] == "failed"
    assert "changed" in record["error"]


# -- 2. resume after the scenario's network was edited ------------------------------


@pytest.mark.sumo
def test_resume_after_the_network_was_edited_is_refused(tmp_path, run_cli):
    scenario = _scenario_with_own_network(tmp_path / "road")
    spec = write_spec(tmp_path / "spec.toml", scenarios=[str(scenario)], agents=["sumo"],
                      seeds=[0, 1], overrides={"episode": {"duration_s": 8}})
    out = tmp_path / "out"
    assert run_cli("--quiet", "batch", spec, "--workers", "1", "--out", out).status == 0
    network = tmp_path / "road" / "road.net.xml"
    stored = _manifest(out)["inputs"]["network of road"]
    assert stored["path"] == str(network) and len(stored["sha256"]) == 64
    before = (out / "episodes.csv").read_bytes()

    _slow_down(network)
    result = run_cli("--quiet", "batch", spec, "--workers", "1", "--out", out)
    assert result.status == 2
    line = result.error_line()
    assert line.startswith(f"lanesim: error: {network}: the network of road changed (sha256 "
                           f"{stored['sha256'][:12]}… before")
    assert f"since the rows in {out} were written" in line and "new --out" in line
    assert (out / "episodes.csv").read_bytes() == before
    # A new folder runs on the new road.
    assert run_cli("--quiet", "batch", spec, "--workers", "1", "--out",
                   tmp_path / "slow").status == 0


# -- 3. run / eval check the same fingerprints --------------------------------------


@pytest.mark.sumo
def test_eval_after_retraining_to_the_same_path_is_refused(tmp_path, run_cli, model):
    scenario = _scenario_with_own_network(tmp_path / "road")
    out = tmp_path / "eval"
    agent = f"dqn:{model}"
    first = run_cli("--quiet", "eval", scenario, "--agent", agent, "--episodes", "1",
                    "--out", out)
    assert first.status == 0, first.err
    group = _manifest(out)["groups"][0]
    assert (group["scenario"], group["agent"]) == ("road", agent)
    assert set(group["inputs"]) == {"scenario file of road", "network of road",
                                    f"checkpoint of {agent}"}
    again = run_cli("--quiet", "eval", scenario, "--agent", agent, "--episodes", "1",
                    "--out", out)
    assert again.status == 0 and "skipping 1 episode(s)" in again.out  # unchanged: resumes

    before = (out / "episodes.csv").read_bytes()
    _retrain(model)
    result = run_cli("--quiet", "eval", scenario, "--agent", agent, "--episodes", "2",
                     "--out", out)
    assert result.status == 2
    line = result.error_line()
    assert line.startswith(f"lanesim: error: {model}: the checkpoint of {agent} changed")
    assert "skipping" not in result.out and "new --out" in line
    assert (out / "episodes.csv").read_bytes() == before


@pytest.mark.sumo
def test_run_with_other_settings_or_an_edited_network_is_refused(tmp_path, run_cli):
    scenario = _scenario_with_own_network(tmp_path / "road")
    out = tmp_path / "run"
    assert run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--out",
                   out).status == 0
    other = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--safety", "none",
                    "--out", out)
    assert other.status == 2
    assert "were run with other settings (ego.safety" in other.error_line()

    _slow_down(tmp_path / "road" / "road.net.xml")
    edited = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--out", out)
    assert edited.status == 2
    assert "the network of road changed" in edited.error_line()
    assert len(read_rows(out)) == 1


@pytest.mark.sumo
@pytest.mark.slow
def test_a_network_edited_mid_run_stops_it(tmp_path, guard_agents, monkeypatch):
    scenario = _scenario_with_own_network(tmp_path / "road")
    monkeypatch.setenv("LANESIM_TEST_SEED", "0")
    monkeypatch.setenv("LANESIM_TEST_EPISODE", "1")  # episode 0 runs, 1 waits
    out = tmp_path / "run"
    proc = subprocess.Popen(_lanesim("run", scenario, "--agent", PAUSE, "--episodes", "3",
                                     "--out", out),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: any(guard_agents.iterdir()), proc)
        _slow_down(tmp_path / "road" / "road.net.xml")
        (tmp_path / "release").touch()
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 2, err
    (line,) = err.strip().splitlines()
    assert "the network of road changed" in line and "while 'lanesim run' ran" in line
    assert "the run stopped; 1 finished row kept; manifest.json marked failed" in line
    assert keys_of(read_rows(out)) == [("road", PAUSE, 0, 0)]
    assert _manifest(out)["status"] == "failed"
