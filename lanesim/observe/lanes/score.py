"""TuSimple-style scoring of detected lane boundaries against the frame's truth.

As in the TuSimple lane benchmark, each true boundary is sampled at fixed rows
and a predicted boundary is read at the same rows. A predicted point is correct
when it lies within a tolerance of the true one, measured across the line
(``|Δu| · cos(angle)``, TuSimple's ``threshold / cos(angle)`` turned around); a
row the prediction does not reach is wrong. Per frame:

- every true boundary is paired with at most one prediction and vice versa,
  best pairs first (TuSimple lets one prediction serve several truths; we do not);
- **accuracy** = correct points of the paired predictions ÷ true points;
- a pair whose prediction gets ≥ ``match_ratio`` (85 %) of the true boundary's
  points right is a match; an unmatched prediction is a **false positive**, an
  unmatched true boundary a **false negative**; FP rate = FP ÷ predictions and
  FN rate = FN ÷ true boundaries, per frame.

The tolerance is given in metres (default 0.5 m, the frame's scale turns it into
pixels). Every frame is also scored at TuSimple's own 20 px at 1280 px image
width, scaled to our frame's width (5 px = 1.56 m at the default 320 px and
0.3125 m/px). True boundaries with fewer than ``min_true_points`` points in the
frame are not scored, and a prediction that matches one of them is neither
right nor wrong. Summaries average the per-frame rates over frames, as TuSimple
does, and add the ego-lane-index accuracy and the mean absolute offset error.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from lanesim.core.config import check, option
from lanesim.observe.lanes.truth import FrameTruth
from lanesim.observe.lanes.types import LaneDetection


@dataclass(frozen=True)
class ScoreConfig:
    """How detections are judged."""

    tolerance_m: float = option(0.5, min=0.0, min_open=True, doc="A predicted point within "
                                "this distance (across the line) of the truth is correct.")
    tusimple_px_at_1280: float = option(20.0, min=0.0, min_open=True, doc="TuSimple's pixel "
                                        "tolerance at 1280 px image width; scaled to the "
                                        "frame's width.")
    match_ratio: float = option(0.85, min=0.0, min_open=True, max=1.0, doc="A prediction "
                                "matching at least this share of a true boundary's points is "
                                "a match.")
    min_true_points: int = option(5, min=1, doc="True boundaries with fewer points in the "
                                  "frame are not scored.")

    def __post_init__(self) -> None:
        check(self, "score config")

    def tolerances_px(self, width_px: int, metres_per_pixel: float) -> tuple[float, float]:
        """(metric tolerance, TuSimple tolerance) in pixels of a frame this wide."""
        return (self.tolerance_m / metres_per_pixel,
                self.tusimple_px_at_1280 * width_px / 1280.0)


@dataclass(frozen=True)
class MatchResult:
    """TuSimple counts for one frame at one tolerance."""

    true_points: int
    correct_points: int
    true_count: int
    pred_count: int
    matched: int

    @property
    def accuracy(self) -> float:
        return self.correct_points / self.true_points if self.true_points else 1.0

    @property
    def fp(self) -> int:
        return self.pred_count - self.matched

    @property
    def fn(self) -> int:
        return self.true_count - self.matched

    @property
    def fp_rate(self) -> float:
        return self.fp / self.pred_count if self.pred_count else 0.0

    @property
    def fn_rate(self) -> float:
        return self.fn / self.true_count if self.true_count else 0.0


def match_boundaries(pred_u: Sequence[np.ndarray], true_u: Sequence[np.ndarray],
                     tolerance_px: float, true_angle: Sequence[np.ndarray] | None = None,
                     match_ratio: float = 0.85, ignore_u: Sequence[np.ndarray] = ()
                     ) -> MatchResult:
    """TuSimple matching of predicted to true boundaries, all sampled at the same rows.

    ``pred_u`` / ``true_u``: one (R,) array of columns per boundary, NaN where it
    is absent. ``true_angle``: the true lines' angles from the vertical (default 0).
    ``ignore_u``: true boundaries too short to score; predictions matching one of
    them are dropped before counting.
    """
    pred = [np.asarray(p, dtype=float) for p in pred_u]
    if ignore_u and pred:
        pred = [p for p in pred
                if not any(_hits(p, np.asarray(t, float), None, tolerance_px).mean()
                           >= match_ratio for t in ignore_u if np.any(~np.isnan(t)))]
    truth = [np.asarray(t, dtype=float) for t in true_u]
    angles = [None] * len(truth) if true_angle is None else list(true_angle)
    present = [~np.isnan(t) for t in truth]
    counts = [int(m.sum()) for m in present]
    correct = np.zeros((len(truth), len(pred)), dtype=int)
    for i, t in enumerate(truth):
        for j, p in enumerate(pred):
            correct[i, j] = int(_hits(p, t, angles[i], tolerance_px).sum())
    # Best pairs first: each true boundary and each prediction is used once.
    ratio = correct / np.maximum(np.array(counts, dtype=float)[:, None], 1.0)
    used_t, used_p = set(), set()
    correct_total = matched = 0
    for flat in np.argsort(-ratio, axis=None, kind="stable"):
        i, j = divmod(int(flat), len(pred))
        if i in used_t or j in used_p or correct[i, j] == 0:
            continue
        used_t.add(i)
        used_p.add(j)
        correct_total += int(correct[i, j])
        matched += int(ratio[i, j] >= match_ratio)
    return MatchResult(true_points=sum(counts), correct_points=correct_total,
                       true_count=len(truth), pred_count=len(pred), matched=matched)


def _hits(pred: np.ndarray, truth: np.ndarray, angle: np.ndarray | None,
          tolerance_px: float) -> np.ndarray:
    """Boolean per true point: the prediction is there and within tolerance."""
    present = ~np.isnan(truth)
    cos = np.cos(angle[present]) if angle is not None else 1.0
    d = np.abs(pred[present] - truth[present]) * cos
    return np.nan_to_num(d, nan=np.inf) <= tolerance_px


@dataclass(frozen=True)
class FrameScore:
    """One frame's score at the metric tolerance and at TuSimple's pixel tolerance."""

    metric: MatchResult
    tusimple: MatchResult
    true_ego_lane_index: int | None
    detected_ego_lane_index: int | None
    true_offset_m: float
    detected_offset_m: float
    true_lane_count: int
    detected_lane_count: int
    confidence: float
    elapsed_ms: float

    @property
    def ego_lane_correct(self) -> bool | None:
        """None when the truth has no lane for the ego (off the road, in a junction gap)."""
        if self.true_ego_lane_index is None:
            return None
        return self.detected_ego_lane_index == self.true_ego_lane_index

    @property
    def offset_error_m(self) -> float:
        """|detected − true| offset; NaN unless both found the ego's lane."""
        if self.true_ego_lane_index is None or self.detected_ego_lane_index is None:
            return math.nan
        return abs(self.detected_offset_m - self.true_offset_m)

    def row(self) -> dict[str, float | int | str]:
        """A flat dict for the per-frame CSV."""
        def idx(v: int | None) -> int | str:
            return "" if v is None else v

        m, t = self.metric, self.tusimple
        return {
            "true_boundaries": m.true_count, "detected_boundaries": m.pred_count,
            "accuracy": m.accuracy, "fp": m.fp, "fn": m.fn,
            "accuracy_tusimple": t.accuracy, "fp_tusimple": t.fp, "fn_tusimple": t.fn,
            "true_lane_count": self.true_lane_count,
            "detected_lane_count": self.detected_lane_count,
            "true_ego_lane": idx(self.true_ego_lane_index),
            "detected_ego_lane": idx(self.detected_ego_lane_index),
            "ego_lane_correct": "" if self.ego_lane_correct is None
            else int(self.ego_lane_correct),
            "true_offset_m": self.true_offset_m, "detected_offset_m": self.detected_offset_m,
            "offset_error_m": self.offset_error_m, "confidence": self.confidence,
            "elapsed_ms": self.elapsed_ms,
        }


def score_frame(detection: LaneDetection, truth: FrameTruth,
                config: ScoreConfig | None = None) -> FrameScore:
    """Score one detection against the truth of the same frame."""
    config = config or ScoreConfig()
    tol_m, tol_t = config.tolerances_px(truth.frame_size_px[1], truth.metres_per_pixel)
    scored = [b for b in truth.boundaries if b.point_count >= config.min_true_points]
    ignored = [b.u for b in truth.boundaries if b.point_count < config.min_true_points]
    pred = [b.u_at(truth.rows) for b in detection.boundaries]
    true_u = [b.u for b in scored]
    angles = [b.angle_rad for b in scored]
    metric, tusimple = (match_boundaries(pred, true_u, tol, angles, config.match_ratio, ignored)
                        for tol in (tol_m, tol_t))
    return FrameScore(metric=metric, tusimple=tusimple,
                      true_ego_lane_index=truth.ego_lane_index,
                      detected_ego_lane_index=detection.ego_lane_index,
                      true_offset_m=truth.ego_offset_m, detected_offset_m=detection.ego_offset_m,
                      true_lane_count=truth.lane_count, detected_lane_count=detection.lane_count,
                      confidence=detection.confidence, elapsed_ms=detection.elapsed_ms)


@dataclass(frozen=True)
class ScoreSummary:
    """Scores over many frames (per-frame rates averaged over frames, as TuSimple does)."""

    frames: int
    accuracy: float
    fp_rate: float
    fn_rate: float
    accuracy_tusimple: float
    fp_rate_tusimple: float
    fn_rate_tusimple: float
    ego_lane_accuracy: float
    """Share of frames (with a true ego lane) whose detected ego lane index is right."""
    offset_error_m: float
    """Mean |detected − true| ego offset over the frames where both found the ego's lane."""
    mean_ms: float
    median_ms: float

    def row(self) -> dict[str, float | int]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def summarise(scores: Iterable[FrameScore]) -> ScoreSummary:
    """Average frame scores; NaN everywhere for no frames."""
    scores = list(scores)
    if not scores:
        nan = math.nan
        return ScoreSummary(0, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan)

    def mean(values) -> float:
        values = [v for v in values if v is not None and not math.isnan(v)]
        return float(np.mean(values)) if values else math.nan

    lanes = [s.ego_lane_correct for s in scores if s.ego_lane_correct is not None]
    ms = [s.elapsed_ms for s in scores]
    return ScoreSummary(
        frames=len(scores),
        accuracy=mean(s.metric.accuracy for s in scores),
        fp_rate=mean(s.metric.fp_rate for s in scores),
        fn_rate=mean(s.metric.fn_rate for s in scores),
        accuracy_tusimple=mean(s.tusimple.accuracy for s in scores),
        fp_rate_tusimple=mean(s.tusimple.fp_rate for s in scores),
        fn_rate_tusimple=mean(s.tusimple.fn_rate for s in scores),
        ego_lane_accuracy=float(np.mean(lanes)) if lanes else math.nan,
        offset_error_m=mean(s.offset_error_m for s in scores),
        mean_ms=float(np.mean(ms)), median_ms=float(np.median(ms)))
