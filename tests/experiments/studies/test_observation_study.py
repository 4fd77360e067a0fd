"""The study harness (lanesim.experiments.study) on the observation study's spec and on
hand-made paired.csv files whose intervals are computed by hand."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from lanesim.core import config
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import load_scenario
from lanesim.experiments.study import StudyRun, arm_table, plan, study_runs, train_missing

T2 = 4.30265273  # t(0.975, 2)
REPO = Path(__file__).resolve().parents[3]
SPEC = REPO / "studies" / "specs" / "observation_study.toml"
ROAD_VIEW = REPO / "studies" / "scenarios" / "highway3_dense_roadview.toml"
ROOT = Path("runs/observation_study")
ARMS = ("sensor", "image", "image_road", "both", "both_road")
HEAD = ("agent,episodes,collision_episodes,avg_speed_kmh_ratio_mean,"
        "avg_speed_kmh_ratio_ci95_low,avg_speed_kmh_ratio_ci95_high\n")


def test_the_observation_spec_evaluates_every_arm_with_three_training_seeds():
    agents = list(config.read_toml(SPEC)["agents"])
    runs = study_runs(agents, ROOT, ARMS)
    assert sorted((r.arm, r.seed) for r in runs) == sorted(
        (arm, seed) for arm in ARMS for seed in (7, 8, 9))
    assert all(r.folder == ROOT / f"{r.arm}_seed{r.seed}" for r in runs)
    assert {"sumo", "keep_lane"} <= set(agents)


def test_an_agent_outside_the_study_is_refused():
    with pytest.raises(LanesimError, match="not runs/observation_study/<arm>_seed<N>"):
        study_runs(["dqn:runs/elsewhere/checkpoint.pt"], ROOT, ARMS)
    with pytest.raises(LanesimError, match="one of the arms"):
        study_runs(["dqn:runs/observation_study/kinematics_seed7/checkpoint.pt"], ROOT, ARMS)


def test_plan_names_each_arm_and_seed_as_the_spec_does():
    runs = plan(Path("runs/lag_study"), ["inline", "thread"], [7, 8])
    assert [(r.arm, r.seed) for r in runs] == [("inline", 7), ("thread", 7), ("inline", 8),
                                              ("thread", 8)]
    assert runs[0].agent == "dqn:runs/lag_study/inline_seed7/checkpoint.pt"


def test_train_missing_trains_only_unfinished_runs_and_resumes_interrupted_ones(tmp_path):
    finished, interrupted, fresh = plan(tmp_path, ["a", "b", "c"], [1])
    for run in (finished, interrupted, fresh):
        run.folder.mkdir()
    (finished.folder / "done").write_text("3.50\n")
    (interrupted.folder / "checkpoint.pt").write_bytes(b"")
    calls = []
    minutes = train_missing([finished, interrupted, fresh],
                            lambda run, resume: calls.append((run.arm, resume)),
                            log=lambda *_: None)
    assert calls == [("b", True), ("c", False)]
    assert minutes[finished] == 3.5
    assert (fresh.folder / "done").is_file()


def test_the_road_view_scenario_is_highway3_dense_but_for_the_image():
    dense = load_scenario("highway3/dense")
    road = load_scenario(ROAD_VIEW)
    assert road.observation.image_ground_m == (30.0, 120.0)
    assert road.observation.image_ahead_fraction == 0.7
    assert dense.observation.image_ground_m == (100.0, 100.0)
    for part in ("network", "traffic", "ego", "episode", "reward"):
        assert getattr(road, part) == getattr(dense, part), part
    view_keys = {"image_across_m", "image_along_m", "image_ahead_fraction"}
    assert {k: v for k, v in dataclasses.asdict(road.observation).items()
            if k not in view_keys} == {k: v for k, v in
                                       dataclasses.asdict(dense.observation).items()
                                       if k not in view_keys}


def test_table_gives_each_seed_and_the_arm_mean_with_its_t_interval(tmp_path):
    runs = plan(ROOT, ["sensor"], (7, 8, 9))
    lines = [f"{run.agent},40,{c},{r},{r - 0.01},{r + 0.01}\n"
             for run, (r, c) in zip(runs, ((1.01, 0), (1.02, 1), (1.06, 0)), strict=True)]
    paired = tmp_path / "paired.csv"
    paired.write_text(HEAD + "".join(lines) + "keep_lane,40,0,0.9,0.88,0.92\n")
    text = arm_table(paired, runs + plan(ROOT, ["image"], (7,)))
    # ratios 1.01, 1.02, 1.06: mean 1.03, sd √((0.02² + 0.01² + 0.03²)/2) = √0.0007
    half = T2 * math.sqrt(0.0007) / math.sqrt(3)
    mean_line = next(line for line in text.splitlines() if "mean of 3" in line)
    assert f"| {1.03:.3f} | {1.03 - half:.3f}–{1.03 + half:.3f} " in mean_line
    assert "range 1.010–1.060" in mean_line
    assert "| sensor | 8 | 1.020 | 1.010–1.030 | 1/40 |" in text
    assert "| keep_lane | | 0.900 | 0.880–0.920 | 0/40 |" in text
    assert "image" not in text  # an arm without models gets no rows


def test_table_gives_arm_differences_paired_by_training_seed(tmp_path):
    arms = {"image": (1.00, 1.02, 1.01), "image_road": (1.03, 1.04, 1.06)}
    runs = plan(ROOT, arms, (7, 8, 9))
    values = {(arm, seed): r for arm, rs in arms.items()
              for seed, r in zip((7, 8, 9), rs, strict=True)}
    paired = tmp_path / "paired.csv"
    paired.write_text(HEAD + "".join(f"{run.agent},40,0,{values[(run.arm, run.seed)]}," * 1
                                     + f"{values[(run.arm, run.seed)]},"
                                     f"{values[(run.arm, run.seed)]}\n" for run in runs))
    text = arm_table(paired, runs, [(("image_road",), ("image",)), (("sensor",), ("image",))])
    diffs = [0.03, 0.02, 0.05]
    mean = sum(diffs) / 3
    sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / 2)
    half = T2 * sd / math.sqrt(3)
    line = next(line for line in text.splitlines() if line.startswith("| image_road − image "))
    assert f"| 3 | {mean:+.3f} | {mean - half:+.3f} … {mean + half:+.3f} |" in line
    assert "sensor" not in text  # contrasts with an arm without models are left out


def test_training_minutes_get_their_column(tmp_path):
    runs = plan(ROOT, ["inline"], (7,))
    paired = tmp_path / "paired.csv"
    paired.write_text(HEAD + f"{runs[0].agent},40,0,1.0,0.99,1.01\n")
    text = arm_table(paired, runs, minutes={runs[0]: 12.25})
    assert text.splitlines()[0].endswith("train min |")
    assert "| inline | 7 | 1.000 | 0.990–1.010 | 0/40 | 12.2 |" in text
    assert isinstance(runs[0], StudyRun)
