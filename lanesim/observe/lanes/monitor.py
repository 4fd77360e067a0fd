"""Lane detection riding along an episode: detect, score against the truth, keep the tally.

The environment hands a :class:`LaneMonitor` each decision's full-resolution
frame and ego state. The monitor runs the bird's-eye detector on the frame,
projects the network's true boundaries with the renderer's own transform,
scores the one against the other (:mod:`lanesim.observe.lanes.score`), and keeps every
frame's score so the episode's KPI row can carry the detection accuracy. The
latest detection and truth are kept for the observation and the video overlay.
No SUMO here: the renderer and the ego state are used through their attributes.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from lanesim.observe.lanes.birdseye import BirdsEyeDetector
from lanesim.observe.lanes.birdseye_config import BirdsEyeConfig
from lanesim.observe.lanes.overlay import OverlayStyle, draw_lanes
from lanesim.observe.lanes.score import (
    FrameScore,
    ScoreConfig,
    ScoreSummary,
    score_frame,
    summarise,
)
from lanesim.observe.lanes.truth import FrameTruth, LaneTruth
from lanesim.observe.lanes.types import LaneDetection
from lanesim.sim.sumo import EgoState

if TYPE_CHECKING:  # type hints only: the network and the renderer load sumolib
    from lanesim.observe.render import BirdsEyeRenderer
    from lanesim.sim.network import RoadNetwork

#: KPI columns a lane-detection episode adds (DESIGN.md §5), in order.
KPI_COLUMNS = ("lane_detection_accuracy", "lane_detection_fp_rate", "lane_detection_fn_rate",
               "lane_detection_ego_lane_accuracy", "lane_detection_offset_error_m",
               "lane_detection_ms")


class LaneMonitor:
    """Runs detection on each decision's frame and scores it (see the module doc)."""

    def __init__(self, network: RoadNetwork, renderer: BirdsEyeRenderer,
                 detector: BirdsEyeConfig | None = None, scoring: ScoreConfig | None = None
                 ) -> None:
        self.renderer = renderer
        base = detector or BirdsEyeConfig()
        if base.metres_per_pixel != renderer.metres_per_pixel:
            base = replace(base, metres_per_pixel=float(renderer.metres_per_pixel))
        self.detector = BirdsEyeDetector(base)
        self.truth = LaneTruth(network)
        self.scoring = scoring or ScoreConfig()
        self.scores: list[FrameScore] = []
        self.detection: LaneDetection | None = None
        self.frame_truth: FrameTruth | None = None
        self.score: FrameScore | None = None

    def reset(self) -> None:
        """A new episode: forget the tally."""
        self.scores.clear()
        self.detection = self.frame_truth = self.score = None

    def observe(self, frame: np.ndarray, ego: EgoState) -> LaneDetection:
        """Detect on this decision's frame and score it; return the detection."""
        self.detection = self.detector.detect(frame)
        self.frame_truth = self.truth.frame(self.renderer, ego)
        self.score = score_frame(self.detection, self.frame_truth, self.scoring)
        self.scores.append(self.score)
        return self.detection

    def summary(self) -> ScoreSummary:
        return summarise(self.scores)

    def kpi(self) -> dict[str, float]:
        """The episode's detection columns for the KPI row."""
        s = self.summary()
        values = (s.accuracy, s.fp_rate, s.fn_rate, s.ego_lane_accuracy, s.offset_error_m,
                  s.mean_ms)
        return dict(zip(KPI_COLUMNS, values, strict=True))

    def info(self) -> dict[str, Any]:
        """This decision's estimate and score, for the step's ``info``."""
        d, s = self.detection, self.score
        if d is None or s is None:
            return {}
        return {"ego_lane_index": d.ego_lane_index, "ego_offset_m": d.ego_offset_m,
                "lane_count": d.lane_count, "confidence": d.confidence,
                "accuracy": s.metric.accuracy, "fp": s.metric.fp, "fn": s.metric.fn,
                "ego_lane_correct": s.ego_lane_correct,
                "offset_error_m": s.offset_error_m if not math.isnan(s.offset_error_m) else None}

    def overlay(self, frame: np.ndarray, remap=None, caption: bool = True) -> np.ndarray:
        """``frame`` with the latest detected (magenta) and true (green) boundaries.

        ``remap`` maps the detection frame's pixels to ``frame``'s when ``frame`` is
        another view of the same moment (a ``road_up`` video frame).
        """
        accuracy = self.score.metric.accuracy if self.score is not None else None
        style = OverlayStyle(caption=caption)
        return draw_lanes(frame, self.detection, self.frame_truth, accuracy, style, remap=remap)

    def summary_line(self) -> str | None:
        """One line for the HUD: the estimate and its accuracy."""
        d, s = self.detection, self.score
        if d is None:
            return None
        lane = "?" if d.ego_lane_index is None else str(d.ego_lane_index + 1)
        acc = f" acc {s.metric.accuracy:.0%}" if s is not None else ""
        return f"det {lane}/{d.lane_count}{acc}"
