"""The seed study's plan and table (studies/seed_study.py, studies/specs/seed_study.toml)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from lanesim.core import config
from lanesim.core.scenario import load_scenario
from studies.seed_study import ARMS, ROAD_VIEW, SPEC, study_runs, table

T2 = 4.30265273  # t(0.975, 2)


def test_the_spec_evaluates_every_arm_with_three_training_seeds():
    runs = study_runs(list(config.read_toml(SPEC)["agents"]))
    assert sorted((arm, seed) for arm, seed, _ in runs) == sorted(
        (arm, seed) for arm in ARMS for seed in (7, 8, 9))
    assert all(folder == Path(f"runs/seed_study/{arm}_seed{seed}") for arm, seed, folder in runs)
    assert {"sumo", "keep_lane"} <= set(config.read_toml(SPEC)["agents"])


def test_an_agent_outside_the_study_is_refused():
    with pytest.raises(SystemExit, match="not runs/seed_study/<arm>_seed<N>"):
        study_runs(["dqn:runs/elsewhere/checkpoint.pt"])
    with pytest.raises(SystemExit):
        study_runs(["dqn:runs/seed_study/kinematics_seed7/checkpoint.pt"])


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
    runs = [("sensor", seed, Path(f"runs/seed_study/sensor_seed{seed}")) for seed in (7, 8, 9)]
    head = ("agent,episodes,collision_episodes,avg_speed_kmh_ratio_mean,"
            "avg_speed_kmh_ratio_ci95_low,avg_speed_kmh_ratio_ci95_high\n")
    lines = [f"dqn:runs/seed_study/sensor_seed{seed}/checkpoint.pt,40,{c},{r},{r - 0.01},"
             f"{r + 0.01}\n" for seed, r, c in ((7, 1.01, 0), (8, 1.02, 1), (9, 1.06, 0))]
    paired = tmp_path / "paired.csv"
    paired.write_text(head + "".join(lines) + "keep_lane,40,0,0.9,0.88,0.92\n")
    text = table(paired, runs)
    # ratios 1.01, 1.02, 1.06: mean 1.03, sd √((0.02² + 0.01² + 0.03²)/2) = √0.0007
    half = T2 * math.sqrt(0.0007) / math.sqrt(3)
    mean_line = next(line for line in text.splitlines() if " mean " in line)
    assert f"{1.03:.3f} {1.03 - half:8.3f}–{1.03 + half:.3f}" in mean_line
    assert "range 1.010–1.060" in mean_line
    assert "1/40" in text and "0.900" in text
    assert "image" not in text  # an arm without models gets no rows


def test_table_gives_arm_differences_paired_by_training_seed(tmp_path):
    arms = {"image": (1.00, 1.02, 1.01), "image_road": (1.03, 1.04, 1.06)}
    runs = [(arm, seed, Path(f"runs/seed_study/{arm}_seed{seed}")) for arm in arms
            for seed in (7, 8, 9)]
    head = ("agent,episodes,collision_episodes,avg_speed_kmh_ratio_mean,"
            "avg_speed_kmh_ratio_ci95_low,avg_speed_kmh_ratio_ci95_high\n")
    lines = [f"dqn:runs/seed_study/{arm}_seed{seed}/checkpoint.pt,40,0,{r},{r},{r}\n"
             for arm, values in arms.items() for seed, r in zip((7, 8, 9), values, strict=True)]
    paired = tmp_path / "paired.csv"
    paired.write_text(head + "".join(lines))
    text = table(paired, runs)
    # per seed 0.03, 0.02, 0.05: mean 0.0333, sd √(((−0.0033)² + 0.0133² + 0.0167²)/2)
    diffs = [0.03, 0.02, 0.05]
    mean = sum(diffs) / 3
    sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / 2)
    half = T2 * sd / math.sqrt(3)
    line = next(line for line in text.splitlines() if line.startswith("image_road − image "))
    assert f"{3:5d} {mean:+7.3f} {mean - half:+8.3f} … {mean + half:+.3f}" in line
    assert "sensor" not in text  # contrasts with an arm without models are left out
