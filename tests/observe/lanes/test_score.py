"""TuSimple-style scorer: hand-made predictions with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanesim.core.errors import LanesimError
from lanesim.observe.lanes.score import (
    FrameScore,
    ScoreConfig,
    match_boundaries,
    score_frame,
    summarise,
)
from lanesim.observe.lanes.truth import FrameTruth, TrueBoundary, sample_rows
from lanesim.observe.lanes.types import DetectedBoundary, EgoLane, LaneDetection

ROWS = sample_rows(320, 8)
MPP = 0.3125
TOL_PX = 0.5 / MPP  # 1.6 px


def lines(*columns: float) -> list[np.ndarray]:
    return [np.full(len(ROWS), c, dtype=float) for c in columns]


def test_sample_rows_are_evenly_spread_pixel_rows():
    assert len(ROWS) == 40 and ROWS[1] - ROWS[0] == 8
    assert ROWS[0] >= 0 and ROWS[-1] <= 319 and ROWS[0] == pytest.approx(319 - ROWS[-1])


def test_perfect_prediction_scores_full_marks():
    truth = lines(140.0, 151.2, 162.4, 173.6)
    m = match_boundaries(truth, truth, TOL_PX)
    assert m.accuracy == 1.0 and m.fp == 0 and m.fn == 0
    assert (m.true_points, m.correct_points, m.matched) == (160, 160, 4)


def test_every_point_shifted_beyond_tolerance_is_zero_with_one_fp_and_fn_per_line():
    truth = lines(140.0, 151.2, 162.4)
    shifted = [t + 2.0 for t in truth]  # 0.625 m: beyond 0.5 m
    m = match_boundaries(shifted, truth, TOL_PX)
    assert m.accuracy == 0.0
    assert (m.fp, m.fn) == (3, 3)
    assert m.fp_rate == 1.0 and m.fn_rate == 1.0
    # Just inside the tolerance every point counts.
    inside = match_boundaries([t + 1.5 for t in truth], truth, TOL_PX)
    assert inside.accuracy == 1.0 and inside.fp == inside.fn == 0


def test_a_missing_boundary_is_a_false_negative():
    truth = lines(140.0, 151.2, 162.4, 173.6)
    m = match_boundaries(truth[:3], truth, TOL_PX)
    assert (m.fp, m.fn) == (0, 1)
    assert m.accuracy == pytest.approx(0.75)
    assert m.fn_rate == pytest.approx(0.25)


def test_an_extra_boundary_is_a_false_positive():
    truth = lines(140.0, 151.2)
    m = match_boundaries(truth + lines(200.0), truth, TOL_PX)
    assert (m.fp, m.fn) == (1, 0) and m.accuracy == 1.0
    assert m.fp_rate == pytest.approx(1 / 3)


def test_85_percent_rule_and_missing_rows():
    (truth,) = lines(150.0)
    partial = truth.copy()
    partial[:6] = np.nan  # the prediction stops short: 34 of 40 rows = 85 %
    m = match_boundaries([partial], [truth], TOL_PX)
    assert m.correct_points == 34 and m.matched == 1 and m.fp == 0
    partial[:7] = np.nan  # 33 of 40 = 82.5 %: counted points, but no match
    m = match_boundaries([partial], [truth], TOL_PX)
    assert m.correct_points == 33 and (m.fp, m.fn) == (1, 1)
    assert m.accuracy == pytest.approx(33 / 40)


def test_one_prediction_serves_one_truth_only():
    truth = lines(150.0, 151.0)  # two truths closer than the tolerance
    m = match_boundaries(lines(150.5), truth, TOL_PX)
    assert m.matched == 1 and m.fn == 1 and m.accuracy == pytest.approx(0.5)


def test_distance_is_measured_across_a_leaning_line():
    (truth,) = lines(150.0)
    angle = np.full(len(ROWS), math.radians(60.0))  # cos 60° = 0.5
    m = match_boundaries(lines(152.5), [truth], TOL_PX, [angle])  # 2.5 px along a row = 1.25
    assert m.accuracy == 1.0
    m = match_boundaries(lines(152.5), [truth], TOL_PX)
    assert m.accuracy == 0.0


def test_short_true_boundaries_are_not_scored_nor_their_matches_counted():
    long_truth = np.full(len(ROWS), 150.0)
    stub = np.full(len(ROWS), np.nan)
    stub[:3] = 170.0
    m = match_boundaries(lines(150.0, 170.0), [long_truth], TOL_PX, ignore_u=[stub])
    assert (m.pred_count, m.fp, m.fn, m.accuracy) == (1, 0, 0, 1.0)


def _boundary(column: float, dashed: bool = False) -> DetectedBoundary:
    coeffs = np.array([0.0, column])
    rows = np.arange(0.0, 320.0, 8.0)
    return DetectedBoundary(coeffs, 0.0, 319.0, dashed, 0.3 if dashed else 1.0,
                            np.stack([np.full_like(rows, column), rows], 1),
                            np.zeros((len(rows), 2)))


def _truth(columns, ego: EgoLane) -> FrameTruth:
    bounds = tuple(TrueBoundary(np.full(len(ROWS), c), np.zeros(len(ROWS)), False,
                                np.array([[c, 0.0], [c, 319.0]])) for c in columns)
    return FrameTruth(ROWS, bounds, ego, (320, 320), MPP)


def test_score_frame_uses_metres_and_tusimple_pixels():
    ego = EgoLane(1, 3, 0.1, 154.4, 165.6, True, True)
    truth = _truth([143.2, 154.4, 165.6, 176.8], ego)
    # Off by 2.5 px (0.78 m): wrong at 0.5 m, right at TuSimple's 20 px @ 1280 = 5 px.
    det = LaneDetection(tuple(_boundary(c + 2.5) for c in (143.2, 154.4, 165.6, 176.8)), 3, 1,
                        0.3, 1.0, (320, 320), MPP)
    s = score_frame(det, truth)
    assert s.metric.accuracy == 0.0 and s.tusimple.accuracy == 1.0
    assert s.ego_lane_correct and s.offset_error_m == pytest.approx(0.2)
    assert ScoreConfig().tolerances_px(320, MPP) == pytest.approx((1.6, 5.0))
    wrong = LaneDetection(det.boundaries, 3, 2, 0.0, 1.0, (320, 320), MPP)
    assert score_frame(wrong, truth).ego_lane_correct is False
    unknown = LaneDetection((), 0, None, 0.0, 0.0, (320, 320), MPP)
    s = score_frame(unknown, truth)
    assert s.ego_lane_correct is False and math.isnan(s.offset_error_m)
    assert s.metric.fn == 4 and s.metric.fp_rate == 0.0


def test_summary_averages_frames_like_tusimple():
    ego = EgoLane(0, 1, 0.0, 150.0, 161.2, True, True)
    truth = _truth([150.0, 161.2], ego)
    good = LaneDetection((_boundary(150.0), _boundary(161.2)), 1, 0, 0.0, 1.0, (320, 320), MPP,
                         elapsed_ms=1.0)
    half = LaneDetection((_boundary(150.0),), 0, None, 0.0, 0.0, (320, 320), MPP,
                         elapsed_ms=3.0)
    s = summarise([score_frame(good, truth), score_frame(half, truth)])
    assert s.frames == 2
    assert s.accuracy == pytest.approx(0.75) and s.fn_rate == pytest.approx(0.25)
    assert s.fp_rate == 0.0 and s.ego_lane_accuracy == pytest.approx(0.5)
    assert s.mean_ms == pytest.approx(2.0)
    assert summarise([]).frames == 0
    assert isinstance(score_frame(good, truth), FrameScore)


def test_bad_score_config_is_a_lanesim_error():
    with pytest.raises(LanesimError, match="tolerance_m"):
        ScoreConfig(tolerance_m=0)
    with pytest.raises(LanesimError, match="match_ratio"):
        ScoreConfig(match_ratio=1.5)
