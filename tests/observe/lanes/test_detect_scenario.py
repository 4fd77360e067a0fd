"""Lane detection in real SUMO episodes: the env wiring and ``lanesim detect SCENARIO``."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pytest

from lanesim.cli import main
from lanesim.env import LanesimEnv
from lanesim.env.episode import COLUMNS
from lanesim.observe.lanes.monitor import KPI_COLUMNS
from tests.roads import short_highway3_scenario


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    return short_highway3_scenario(tmp_path_factory.mktemp("scen"), 900, 20, 4)


@pytest.mark.sumo
def test_env_runs_detection_each_decision(short_scenario):
    with LanesimEnv(short_scenario, render_mode="rgb_array",
                    overrides={"observation": {"lane_detection": True}}) as env:
        assert env.observation_space["ego"].shape == (9,)
        obs, info = env.reset(seed=3)
        det = info["lane_detection"]
        assert det["ego_lane_index"] == info["lane_index"]  # detected = SUMO's lane
        assert abs(obs["ego"][6] * 2 - det["ego_lane_index"]) < 1e-6  # ÷ (3 lanes − 1)
        assert 0.0 < obs["ego"][8] <= 1.0 and obs["ego"][8] == pytest.approx(det["confidence"])
        while True:
            obs, _, terminated, truncated, info = env.step(1)
            if terminated or truncated:
                break
        kpi = info["kpi"]
        assert set(KPI_COLUMNS) <= set(kpi) and set(KPI_COLUMNS) <= set(COLUMNS)
        assert kpi["lane_detection_accuracy"] > 0.95
        assert kpi["lane_detection_ego_lane_accuracy"] == 1.0
        assert kpi["lane_detection_offset_error_m"] < 0.2 and kpi["lane_detection_ms"] > 0
        picture = env.render()  # the overlay: detected boundaries in magenta
        r, g, b = (picture[:, :, k].astype(int) for k in range(3))
        assert ((r > 200) & (b > 200) & (g < r - 50)).any()
        assert not np.array_equal(picture, env.frame())
    with LanesimEnv(short_scenario) as plain:
        assert plain.observation_space["ego"].shape == (6,) and plain.lane_monitor is None


@pytest.mark.sumo
def test_detect_scenario_writes_scores_csv_and_overlays(tmp_path, short_scenario, capsys):
    out = tmp_path / "det"
    assert main(["--quiet", "detect", short_scenario, "--frames", "12", "--out", str(out),
                 "--augment", "all", "--overlay-every", "4"]) == 0
    printed = capsys.readouterr().out
    assert "accuracy" in printed and "overlays" in printed
    frames = pd.read_csv(out / "frames.csv")
    assert len(frames) == 12 and list(frames["frame"]) == list(range(12))
    assert frames["episode"].max() == 1  # a 4 s episode is 9 decisions: a second one started
    assert {"accuracy", "fp", "fn", "true_ego_lane", "detected_ego_lane",
            "offset_error_m", "elapsed_ms"} <= set(frames.columns)
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 1 and summary["frames"][0] == 12
    assert summary["augment"][0] == "all" and summary["accuracy"][0] > 0.8
    assert math.isclose(summary["accuracy"][0], frames["accuracy"].mean())
    overlays = sorted((out / "overlays").glob("*.png"))
    assert [p.name for p in overlays] == ["frame_00000.png", "frame_00004.png",
                                          "frame_00008.png"]
    picture = cv2.imread(str(overlays[0]))[:, :, ::-1].astype(int)
    assert picture.shape == (640, 640, 3)
    r, g, b = picture[:, :, 0], picture[:, :, 1], picture[:, :, 2]
    assert ((r > 200) & (b > 200) & (g < r - 50)).sum() > 500  # the detected lines
    assert ((g > 200) & (r < 120) & (b < 120)).any()  # and the true ones


def test_detect_scenario_mistakes_are_one_line(tmp_path, capsys):
    assert main(["detect", "highway3/nope", "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("lanesim: error: ")
    assert main(["detect", "highway3/dense", "--augment", "fog",
                 "--out", str(tmp_path / "y")]) == 2
    assert "unknown preset" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()
