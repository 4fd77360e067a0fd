"""Ape-X-style training on a real local Ray: a short run, and an actor killed mid-run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from lanesim.agents.dqn.checkpoint import load_checkpoint
from lanesim.agents.dqn.distributed import EventRecorder, actor_epsilon, replay_events
from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.cli import main

pytest.importorskip("ray")

SCENARIO = ('[network]\nname = "highway3"\n[traffic]\ndensity_veh_h_lane = 800\n'
            'warmup_s = 20\n[episode]\nduration_s = 15\n')


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("scen") / "tiny.toml"
    path.write_text(SCENARIO)
    return str(path)


def train_command(scenario: str, out, steps: int) -> list[str]:
    return [sys.executable, "-m", "lanesim", "--quiet", "train", scenario, "--backend", "ray",
            "--actors", "2", "--obs", "sensor", "--steps", str(steps), "--learning-starts",
            "100", "--test-episodes", "0", "--out", str(out)]


def test_apex_epsilon_ladder():
    assert actor_epsilon(0, 1, 0.4, 7) == 0.4
    assert actor_epsilon(0, 3, 0.4, 7) == pytest.approx(0.4)
    assert actor_epsilon(1, 3, 0.4, 7) == pytest.approx(0.4 ** 4.5)
    assert actor_epsilon(2, 3, 0.4, 7) == pytest.approx(0.4 ** 8)


def test_recorded_events_replay_into_the_same_memory_layout():
    import numpy as np

    sig = {"sensor": [[3, 4], "float32"], "ego": [[2], "float32"]}

    def obs(t):
        return {"sensor": np.full((3, 4), t / 255, np.float32), "ego": np.array([t, 0.0],
                                                                               np.float32)}

    rec, direct = EventRecorder(), ReplayMemory(10, sig)
    for sink in (rec, direct):
        sink.add_observation(0, obs(1), first=True)
        sink.add_transition(0, 2, 1.0, False, obs(2))
        sink.add_transition(0, 3, 0.5, True, obs(3))
    replayed = ReplayMemory(10, sig)
    assert replay_events(replayed, 0, rec.take()) == 2
    assert rec.take() == []
    for name in ("action", "reward", "terminated", "has_transition", "first"):
        assert np.array_equal(getattr(replayed, name), getattr(direct, name))
    assert np.array_equal(replayed.frames["sensor"], direct.frames["sensor"])


@pytest.mark.sumo
def test_short_ray_training_writes_a_checkpoint_that_eval_loads(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    proc = subprocess.run(train_command(tiny, out, 400), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    state = load_checkpoint(out)
    assert state["step"] >= 400 and state["updates"] > 0
    log = pd.read_csv(out / "training.csv")
    assert set(log["actor"]) == {0, 1} and (log["actor_steps_per_s"] > 0).all()
    code = main(["--quiet", "eval", tiny, "--agent", f"dqn:{out / 'checkpoint.pt'}",
                 "--episodes", "1", "--out", str(tmp_path / "eval")])
    assert code == 0


@pytest.mark.sumo
def test_a_killed_actor_is_restarted_and_the_run_finishes(tmp_path, tiny):
    out = tmp_path / "run"
    proc = subprocess.Popen(train_command(tiny, out, 2500), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "training.csv").exists() or \
                len((out / "training.csv").read_text().splitlines()) < 3:
            assert proc.poll() is None, proc.communicate()[1][-2000:]
            assert time.monotonic() < deadline, "training never got going"
            time.sleep(0.5)
        victim = json.loads((out / "actors.json").read_text())["actors"][1]["pid"]
        os.kill(victim, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr[-2000:]
    actors = json.loads((out / "actors.json").read_text())["actors"]
    assert actors[1]["restarts"] == 1 and actors[1]["pid"] != victim
    assert load_checkpoint(out)["step"] >= 2500
    log = pd.read_csv(out / "training.csv")
    assert log["actor_restarts"].max() == 1


@pytest.mark.sumo
def test_a_stopped_ray_run_resumes_from_its_checkpoint(tmp_path, tiny):
    out = tmp_path / "run"
    first = subprocess.run(train_command(tiny, out, 300), capture_output=True, text=True,
                           timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    saved = load_checkpoint(out)
    resume = [a for a in train_command(tiny, out, 700) if a not in ("--out", str(out))]
    resumed = subprocess.run([*resume, "--resume", str(out)], capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    state = load_checkpoint(out)
    assert state["step"] >= 700 and state["updates"] > saved["updates"]
    assert state["episode"] > saved["episode"]
    log = pd.read_csv(out / "training.csv")
    assert log["step"].is_monotonic_increasing and log["step"].max() >= 700
