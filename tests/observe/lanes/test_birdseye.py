"""The bird's-eye detector on rendered frames of the bundled roads, scored on the truth."""

from __future__ import annotations

import numpy as np
import pytest

from lanesim.core.errors import LanesimError
from lanesim.observe.lanes.birdseye import BirdsEyeDetector, _polyfit
from lanesim.observe.lanes.birdseye_config import BirdsEyeConfig
from lanesim.observe.lanes.overlay import draw_lanes
from lanesim.observe.lanes.score import score_frame
from lanesim.observe.lanes.truth import LaneTruth
from lanesim.observe.render import BirdsEyeRenderer
from tests.scene import ego_on_lane, pose_on_lane, road_ego_at, vehicles

MPP = 0.3125


@pytest.fixture(scope="module")
def detector() -> BirdsEyeDetector:
    return BirdsEyeDetector()


def traffic(network, edge: str, s_m: float):
    """A few cars and a truck around ``s_m`` on ``edge``, in their lanes."""
    specs = []
    for lane, ds, length, width, kind in ((0, 25.0, 12.0, 2.5, "truck"), (2, -18.0, 4.5, 1.8,
                                          "car"), (1, 35.0, 4.5, 1.8, "car"),
                                          (0, -30.0, 4.5, 1.8, "car")):
        centre, heading = pose_on_lane(network, f"{edge}_{lane}", s_m + ds)
        specs.append((centre, heading, length, width, kind))
    return vehicles(*specs)


def test_straight_highway3_frame_finds_the_four_boundaries(highway3, highway3_renderer,
                                                           detector):
    ego = ego_on_lane(highway3, "e1_1", 500.0)
    frame = highway3_renderer.render(ego, traffic(highway3, "e1", 500.0))
    det = detector.detect(frame)
    truth = LaneTruth(highway3).frame(highway3_renderer, ego)
    score = score_frame(det, truth)
    assert len(det.boundaries) == 4
    assert score.metric.matched == 4 and score.metric.fp == score.metric.fn == 0
    assert score.metric.accuracy >= 0.97
    # Left to right at the ego row: solid, dashed, dashed, solid, 3.5 m apart.
    assert [b.dashed for b in det.boundaries] == [False, True, True, False]
    cols = [float(b.u_at(np.array([160.0]))[0]) for b in det.boundaries]
    assert np.diff(cols) == pytest.approx([3.5 / MPP] * 3, abs=0.5)
    assert (det.ego_lane_index, det.lane_count) == (1, 3)
    assert abs(det.ego_offset_m) < 0.1 and det.confidence > 0.8
    # Ego-frame metres: x ahead, y left; the solid left edge is 5.25 m to the left.
    left = det.boundaries[0].points_m
    assert left[:, 1] == pytest.approx(5.25, abs=0.15)
    assert left[0, 0] == pytest.approx(50.0, abs=0.5) and left[-1, 0] < -49


def test_offset_and_lane_index_follow_the_ego(highway3, highway3_renderer, detector):
    # 0.8 m left of the right lane's centre.
    ego = road_ego_at((1500.0, -3.5 + 0.8), 90.0, lane_index=0, lane_id="e1_0")
    det = detector.detect(highway3_renderer.render(ego))
    assert (det.ego_lane_index, det.lane_count) == (0, 3)
    assert det.ego_offset_m == pytest.approx(0.8, abs=0.1)


def test_curved_road_is_followed(curved, detector):
    renderer = BirdsEyeRenderer(curved)
    for lane_id, s in (("e1_2", 140.0), ("e3_0", 350.0)):  # 400 m and 1000 m curves
        ego = ego_on_lane(curved, lane_id, s)
        det = detector.detect(renderer.render(ego))
        truth = LaneTruth(curved).frame(renderer, ego)
        score = score_frame(det, truth)
        assert len(det.boundaries) == 5 and score.metric.fp == score.metric.fn == 0
        assert score.metric.accuracy >= 0.97
        assert det.ego_lane_index == truth.ego_lane_index
        # The fits bend with the road: the same sag as the truth, not straight lines.
        for b, t in zip(det.boundaries, sorted(truth.boundaries, key=lambda t: t.u[20]),
                        strict=True):
            rows = truth.rows
            sag_true = t.u[20] - (t.u[0] + t.u[-1]) / 2
            u = b.u_at(rows)
            assert u[20] - (u[0] + u[-1]) / 2 == pytest.approx(sag_true, abs=1.0)
        assert abs(truth.boundaries[0].u[20] - (truth.boundaries[0].u[0]
                                               + truth.boundaries[0].u[-1]) / 2) > 1.0


def test_a_vehicle_hiding_a_marking_does_not_hide_the_boundary(highway3, highway3_renderer,
                                                                detector):
    ego = road_ego_at((1500.0, 0.0), 90.0)
    # A truck straddling the dashed 0|1 line (y = -1.75) alongside the ego, and a car on
    # the solid right edge further ahead: 12 m and 4.5 m of paint hidden.
    hide = vehicles(((1503.0, -1.75), 90.0, 12.0, 2.5, "truck"),
                    ((1530.0, -5.25), 90.0, 4.5, 1.8, "car"))
    frame = highway3_renderer.render(ego, hide)
    col = round(160 + 1.75 / MPP)
    assert (frame[135:165, col] == (245, 170, 35)).all()  # the paint there is under the truck
    det = detector.detect(frame)
    score = score_frame(det, LaneTruth(highway3).frame(highway3_renderer, ego))
    assert score.metric.matched == 4 and score.metric.fp == 0
    hidden = [b for b in det.boundaries
              if abs(float(b.u_at(np.array([160.0]))[0]) - (160 + 1.75 / MPP)) < 1.6]
    assert len(hidden) == 1 and hidden[0].v_min == 0 and hidden[0].v_max == 319
    assert det.ego_lane_index == 1


def test_nothing_on_the_frame_means_no_lane(highway3_renderer, detector):
    ego = road_ego_at((1500.0, 300.0), 90.0)  # far off the road: grass only
    det = detector.detect(highway3_renderer.render(ego))
    assert det.boundaries == () and det.ego_lane_index is None and det.confidence == 0.0
    gray = np.zeros((320, 320), np.uint8)
    assert detector.detect(gray).boundaries == ()
    with pytest.raises(LanesimError, match="frame of shape"):
        detector.detect(np.zeros((4, 4, 4), np.uint8))


def test_overlay_shows_detected_and_true_lines(highway3, highway3_renderer, detector):
    ego = ego_on_lane(highway3, "e1_1", 500.0)
    frame = highway3_renderer.render(ego)
    det = detector.detect(frame)
    truth = LaneTruth(highway3).frame(highway3_renderer, ego)
    picture = draw_lanes(frame, det, truth, accuracy=1.0, scale=2)
    assert picture.shape == (640, 640, 3)
    r, g, b = (picture[:, :, k].astype(int) for k in range(3))
    magenta = (r > 200) & (b > 200) & (g < r - 50)
    assert magenta[100:600].any(axis=1).mean() > 0.9  # detected lines on nearly every row
    assert not np.array_equal(draw_lanes(frame, None, truth), frame)


def test_config_is_checked_and_polynomial_fit_is_exact():
    with pytest.raises(LanesimError, match="blur_kernel_px"):
        BirdsEyeConfig(blur_kernel_px=4)
    with pytest.raises(LanesimError, match="poly_degree"):
        BirdsEyeConfig(poly_degree=5)
    v = np.linspace(0, 319, 60)
    u = 4e-4 * (v - 100) ** 2 + 0.05 * v + 150
    np.testing.assert_allclose(_polyfit(v, u, 2, 160.0), np.polyfit(v, u, 2), rtol=1e-9)
