"""Smoke tests of examples/: each script runs as a user runs it (a subprocess of this
interpreter, in a fresh folder) with a tiny budget, and leaves what its docstring says.

``examples/sb3_dqn.py`` is run by ``tests/env/test_ecosystem.py`` (through its
``get_options``/``main``); every other example is run here, and a test checks that
no example is left without a smoke test.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.sumo

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
#: The examples smoke-tested elsewhere, and where.
TESTED_ELSEWHERE = {"sb3_dqn.py": "tests/env/test_ecosystem.py"}
#: The examples this module runs (one test each, below).
TESTED_HERE = {"drive_episode.py", "sb3_ppo.py", "own_policy_batch.py", "own_road.py",
               "batch_sweep.toml"}
POLICY = "python:own_policy_batch:RightLaneCruiser"


def run(args: list[str | Path], cwd: Path, timeout_s: float = 180,
        pythonpath: Path | None = None) -> str:
    """Run ``python ARGS`` in ``cwd``; its stdout, after checking it exited 0."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(pythonpath),
                                                       env.get("PYTHONPATH", "")) if p)
    done = subprocess.run([sys.executable, *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, f"{args} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done.stdout


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_every_example_has_a_smoke_test():
    examples = {p.name for p in EXAMPLES.iterdir() if p.suffix in (".py", ".toml")}
    assert examples == TESTED_HERE | set(TESTED_ELSEWHERE)
    for name, test in TESTED_ELSEWHERE.items():
        assert f'"{name}"' in (REPO / test).read_text(), f"{test} no longer runs {name}"


def test_every_example_says_what_it_shows_and_how_to_run_it():
    for path in EXAMPLES.glob("*.py"):
        doc = path.read_text().split('"""')[1]
        assert f"examples/{path.name}" in doc, f"{path.name}: no run command in its docstring"


def test_drive_episode_prints_the_kpi_row_and_saves_frames(tmp_path):
    out = run([EXAMPLES / "drive_episode.py", "--episode-s", "10", "--frames", "frames",
               "--every", "5"], cwd=tmp_path)
    printed = dict(line.split() for line in out.splitlines() if "frames in" not in line)
    for column in ("avg_speed_kmh", "distance_m", "overtakes", "lane_changes", "collisions",
                   "min_ttc_s", "reason", "return"):
        assert column in printed, f"{column} not printed:\n{out}"
    assert 0 < float(printed["avg_speed_kmh"]) < 200
    assert math.isfinite(float(printed["return"]))
    assert printed["reason"] in ("timeout", "arrived", "collision")
    frames = sorted((tmp_path / "frames").glob("decision_*.png"))
    assert [f.name for f in frames] == [f"decision_{d:04d}.png" for d in (5, 10, 15, 20)]
    import imageio.v3 as iio

    frame = iio.imread(frames[0])
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0  # a real picture


def test_sb3_ppo_quick_trains_evaluates_and_saves(tmp_path):
    pytest.importorskip("stable_baselines3", reason="the dev extra brings stable-baselines3")
    out = run([EXAMPLES / "sb3_ppo.py", "--quick", "--out", "ppo"], cwd=tmp_path)
    assert "saved ppo/model.zip" in out
    assert (tmp_path / "ppo" / "model.zip").is_file()
    assert (tmp_path / "ppo" / "best_model.zip").is_file()
    evaluations = np.load(tmp_path / "ppo" / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [128, 256]  # both evaluations ran
    assert np.isfinite(evaluations["results"]).all()


def test_own_policy_batch_runs_the_policy_beside_sumo_on_the_same_seeds(tmp_path):
    out = run([EXAMPLES / "own_policy_batch.py", "--seeds", "2", "--episode-s", "10",
               "--out", "report"], cwd=tmp_path, pythonpath=EXAMPLES)
    report = tmp_path / "report"
    assert f"report: {Path('report')}" in out
    for name in ("episodes.csv", "summary.csv", "paired.csv", "manifest.json"):
        assert (report / name).is_file(), name
    episodes = rows(report / "episodes.csv")
    assert sorted((r["agent"], r["seed"]) for r in episodes) == sorted(
        (agent, seed) for agent in (POLICY, "sumo", "keep_lane") for seed in ("0", "1"))
    assert all(r["reason"] != "error" for r in episodes)
    assert all(math.isfinite(float(r["avg_speed_kmh"])) for r in episodes)
    ratio = {r["agent"]: r["avg_speed_kmh_ratio_mean"] for r in rows(report / "paired.csv")}
    assert math.isfinite(float(ratio[POLICY]))  # paired with sumo, seed by seed


def test_own_road_builds_the_road_writes_a_scenario_and_drives_it(tmp_path):
    out = run([EXAMPLES / "own_road.py", "--out", "road", "--length-m", "1500",
               "--warmup-s", "30", "--duration-s", "10"], cwd=tmp_path)
    road = tmp_path / "road"
    for name in ("road.nod.xml", "road.edg.xml", "road.net.xml", "build.json",
                 "scenario.toml"):
        assert (road / name).is_file(), name
    assert 'path = "road.net.xml"' in (road / "scenario.toml").read_text()
    last = out.strip().splitlines()[-1]
    kpi = dict(part.split(" ", 1) for part in last.split(", "))
    assert set(kpi) == {"avg_speed_kmh", "distance_m", "overtakes", "lane_changes",
                        "collisions", "reason"}
    assert 0 < float(kpi["avg_speed_kmh"]) < 200 and kpi["collisions"] == "0"


def test_batch_sweep_spec_runs_one_labelled_scenario_per_density(tmp_path):
    out = run(["-m", "lanesim", "--quiet", "batch", EXAMPLES / "batch_sweep.toml",
               "--seeds", "0", "--out", "sweep"], cwd=tmp_path)
    assert "report: sweep" in out
    episodes = rows(tmp_path / "sweep" / "episodes.csv")
    assert sorted((r["scenario"], r["agent"]) for r in episodes) == sorted(
        (label, agent) for label in ("dense-600", "dense-1200", "dense-1800")
        for agent in ("sumo", "keep_lane"))
    assert all(math.isfinite(float(r["avg_speed_kmh"])) for r in episodes)
    assert (tmp_path / "sweep" / "paired.csv").is_file()  # the spec's baseline = "sumo"
