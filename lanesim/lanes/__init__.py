"""Lane detection on lanesim's bird's-eye frames and on ordinary camera images.

- :mod:`~lanesim.lanes.birdseye` — the seed pipeline (gray, blur, Canny, ROI,
  Hough) plus grouping and polynomial fits on ego-centred heading-up frames:
  :class:`BirdsEyeDetector` → :class:`LaneDetection` (boundaries in pixels and
  ego-frame metres, lane count, ego lane index, offset, confidence);
- :mod:`~lanesim.lanes.frontend` — the seed's front end both detectors share
  (blur, Canny, ROI, Hough; :class:`~lanesim.lanes.frontend.FrontEndConfig`);
- :mod:`~lanesim.lanes.grouping` — the bird's-eye detector's sliding-window
  grouping of marking points into boundaries;
- :mod:`~lanesim.lanes.truth` — the network's painted boundaries projected with
  the renderer's own transform (:class:`LaneTruth`);
- :mod:`~lanesim.lanes.score` — TuSimple-style scoring in metres
  (:func:`score_frame`, :func:`summarise`);
- :mod:`~lanesim.lanes.camera` — the seed pipeline on forward-camera images:
  ROI triangle, left/right lines averaged and extrapolated;
- :mod:`~lanesim.lanes.overlay` — drawing, blended with ``addWeighted(0.8, 1, 1)``;
- :mod:`~lanesim.lanes.monitor` — detection and scoring riding along an episode.

Pure numpy/OpenCV: nothing here imports SUMO.
"""

from lanesim.lanes.birdseye import BirdsEyeConfig, BirdsEyeDetector
from lanesim.lanes.camera import CameraConfig, CameraLanes, detect_camera_lanes
from lanesim.lanes.monitor import LaneMonitor
from lanesim.lanes.overlay import draw_lanes
from lanesim.lanes.score import FrameScore, ScoreConfig, ScoreSummary, score_frame, summarise
from lanesim.lanes.truth import FrameTruth, LaneTruth
from lanesim.lanes.types import DetectedBoundary, LaneDetection

__all__ = [
    "BirdsEyeConfig", "BirdsEyeDetector", "CameraConfig", "CameraLanes", "DetectedBoundary",
    "FrameScore", "FrameTruth", "LaneDetection", "LaneMonitor", "LaneTruth", "ScoreConfig",
    "ScoreSummary", "detect_camera_lanes", "draw_lanes", "score_frame", "summarise",
]
