"""Lane detection on lanesim's bird's-eye frames and on ordinary camera images.

- :mod:`~lanesim.observe.lanes.birdseye` — the classic pipeline (gray, blur, Canny, ROI,
  Hough) plus grouping and polynomial fits on ego-centred heading-up frames:
  :class:`BirdsEyeDetector` → :class:`LaneDetection` (boundaries in pixels and
  ego-frame metres, lane count, ego lane index, offset, confidence);
- :mod:`~lanesim.observe.lanes.frontend` — the classic pipeline's front end both detectors share
  (blur, Canny, ROI, Hough; :class:`~lanesim.observe.lanes.frontend.FrontEndConfig`);
- :mod:`~lanesim.observe.lanes.grouping` — the bird's-eye detector's sliding-window
  grouping of marking points into boundaries;
- :mod:`~lanesim.observe.lanes.truth` — the network's painted boundaries projected with
  the renderer's own transform (:class:`LaneTruth`);
- :mod:`~lanesim.observe.lanes.score` — TuSimple-style scoring in metres
  (:func:`score_frame`, :func:`summarise`);
- :mod:`~lanesim.observe.lanes.camera` — the classic pipeline on forward-camera images:
  ROI triangle, left/right lines averaged and extrapolated;
- :mod:`~lanesim.observe.lanes.overlay` — drawing, blended with ``addWeighted(0.8, 1, 1)``;
- :mod:`~lanesim.observe.lanes.monitor` — detection and scoring riding along an episode.

Pure numpy/OpenCV: nothing here imports SUMO.
"""

from lanesim.observe.lanes.birdseye import BirdsEyeDetector
from lanesim.observe.lanes.birdseye_config import BirdsEyeConfig
from lanesim.observe.lanes.camera import CameraConfig, CameraLanes, detect_camera_lanes
from lanesim.observe.lanes.monitor import LaneMonitor
from lanesim.observe.lanes.overlay import draw_lanes
from lanesim.observe.lanes.score import (
    FrameScore,
    ScoreConfig,
    ScoreSummary,
    score_frame,
    summarise,
)
from lanesim.observe.lanes.truth import FrameTruth, LaneTruth
from lanesim.observe.lanes.types import DetectedBoundary, LaneDetection

__all__ = [
    "BirdsEyeConfig", "BirdsEyeDetector", "CameraConfig", "CameraLanes", "DetectedBoundary",
    "FrameScore", "FrameTruth", "LaneDetection", "LaneMonitor", "LaneTruth", "ScoreConfig",
    "ScoreSummary", "detect_camera_lanes", "draw_lanes", "score_frame", "summarise",
]
