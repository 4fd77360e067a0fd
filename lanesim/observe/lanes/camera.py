"""The classic pipeline on an ordinary forward-camera image: left and right lane lines.

For a dashcam photo or video frame, where the road runs away from the camera
towards a vanishing point, the classic pipeline's steps apply as they were written:

1. grayscale, Gaussian blur 5×5, Canny (50, 150);
2. a **region-of-interest triangle** — by default from the bottom corners of
   the frame (5 % in from each side) to an apex in the middle at 58 % of the
   height, where the road usually meets the horizon; or the user's own;
3. probabilistic Hough (ρ 2 px, θ 1°);
4. segments split by the sign of their slope (image rows grow downwards, so the
   left line rises to the right) and by side of the frame; too flat segments
   (``min_abs_slope``) are not lane lines;
5. each side's segments **averaged** — length-weighted, as ``x = m·y + c`` so
   near-vertical lines stay finite — and **extrapolated** from the bottom of the
   frame up to the ROI's apex (``top_margin`` below it);
6. the two lines blended over the image with ``addWeighted(0.8, 1, 1)``.

Segment lengths and gaps scale with the image height, so the same defaults
work on a 640×360 clip and a 1920×1080 photo. Pure numpy/OpenCV.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from lanesim.core.config import option, redefault
from lanesim.core.errors import LanesimError
from lanesim.observe.lanes.frontend import (
    FrontEndConfig,
    blurred_gray,
    hough_segments,
    roi_mask,
    roi_polygon_px,
)
from lanesim.observe.lanes.overlay import OverlayStyle, draw_segments

#: The default ROI: (x, y) as fractions of (width, height).
DEFAULT_ROI = ((0.05, 1.0), (0.5, 0.58), (0.95, 1.0))


@dataclass(frozen=True)
class CameraConfig(FrontEndConfig):
    """Every parameter of the forward-camera pipeline (blur, Canny and Hough resolution as
    in :class:`~lanesim.observe.lanes.frontend.FrontEndConfig`)."""

    roi: tuple[tuple[float, float], ...] = redefault(
        FrontEndConfig, "roi", DEFAULT_ROI,
        doc="Default region of interest: vertices as fractions (x / W, y / H).")
    hough_threshold: int = redefault(FrontEndConfig, "hough_threshold", 20,
                                     doc="Hough votes a segment needs.")
    min_line_length: float = option(0.04, doc="Shortest segment kept, as a fraction of the "
                                    "image height.")
    max_line_gap: float = option(0.04, doc="Largest gap bridged within a segment, as a "
                                 "fraction of the image height.")
    min_abs_slope: float = option(0.4, min=0.0, doc="Segments flatter than this (|Δy / Δx|) "
                                  "are not lane lines.")
    top_margin: float = option(0.04, doc="Lines end this far (fraction of H) below the ROI's "
                               "apex.")
    line_rgb: tuple[int, int, int] = option((255, 0, 0), min=0, max=255,
                                            doc="Colour of the drawn lines (RGB).")
    line_px: int = option(0, doc="Width of the drawn lines; 0: 1 % of the image height (at "
                          "least 2).")

    _where = "camera lane config"


@dataclass(frozen=True)
class CameraLine:
    """One averaged lane line from the bottom of the image up to ``y_top``."""

    x_bottom: float
    y_bottom: float
    x_top: float
    y_top: float
    segments: int
    """Hough segments averaged into it."""

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.x_bottom, self.y_bottom, self.x_top, self.y_top)


@dataclass(frozen=True)
class CameraLanes:
    """The left and right lane lines of one image (None where none was found)."""

    left: CameraLine | None
    right: CameraLine | None
    roi_px: np.ndarray
    """(k, 2) the region-of-interest polygon used, in pixels."""
    segment_count: int
    """Hough segments found in the ROI."""
    elapsed_ms: float


def default_roi(width: int, height: int, roi: Sequence[tuple[float, float]] = DEFAULT_ROI
                ) -> np.ndarray:
    """ROI vertices in pixels from fractions of the image size."""
    return roi_polygon_px(width, height, roi)


def parse_roi(text: str) -> np.ndarray:
    """``x1,y1,x2,y2,x3,y3[,...]`` (pixels) → (k, 2) vertices; LanesimError if malformed."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise LanesimError("--roi", f"{text!r} is not a list of numbers",
                           "give x1,y1,x2,y2,x3,y3 in pixels") from None
    if len(values) < 6 or len(values) % 2:
        raise LanesimError("--roi", f"{len(values)} numbers",
                           "give at least three x,y pairs: x1,y1,x2,y2,x3,y3")
    return np.array(values, dtype=float).reshape(-1, 2)


def detect_camera_lanes(image_rgb: np.ndarray, roi_px: np.ndarray | None = None,
                        config: CameraConfig | None = None) -> CameraLanes:
    """Find the left and right lane lines of a forward-camera RGB (or gray) image."""
    start = time.perf_counter()
    cfg = config or CameraConfig()
    height, width = image_rgb.shape[:2]
    roi = default_roi(width, height, cfg.roi) if roi_px is None else np.asarray(roi_px, float)
    edges = cv2.Canny(blurred_gray(image_rgb, cfg.blur_kernel_px), cfg.canny_low,
                      cfg.canny_high)
    edges &= roi_mask(edges.shape, roi)
    seg = hough_segments(edges, cfg, max(2, round(cfg.min_line_length * height)),
                         max(1, round(cfg.max_line_gap * height))).astype(float)
    y_bottom = height - 1.0
    y_top = min(float(roi[:, 1].min()) + cfg.top_margin * height, y_bottom)
    centre_x = float(roi[:, 0].mean())
    left = right = None
    if len(seg):
        dx, dy = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = dy / dx
        steep = np.abs(slope) >= cfg.min_abs_slope
        mid_x = (seg[:, 0] + seg[:, 2]) / 2
        left = _average(seg[steep & (slope < 0) & (mid_x < centre_x)], y_bottom, y_top)
        right = _average(seg[steep & (slope > 0) & (mid_x > centre_x)], y_bottom, y_top)
    return CameraLanes(left, right, roi, len(seg), (time.perf_counter() - start) * 1000)


def _average(seg: np.ndarray, y_bottom: float, y_top: float) -> CameraLine | None:
    """Length-weighted mean of segments as ``x = m·y + c``, drawn from bottom to top."""
    if not len(seg):
        return None
    x1, y1, x2, y2 = seg.T
    dy = y2 - y1
    keep = np.abs(dy) > 1e-9
    if not keep.any():
        return None
    x1, y1, x2, y2, dy = x1[keep], y1[keep], x2[keep], y2[keep], dy[keep]
    m = (x2 - x1) / dy
    c = x1 - m * y1
    weight = np.hypot(x2 - x1, dy)
    m_avg = float(np.average(m, weights=weight))
    c_avg = float(np.average(c, weights=weight))
    return CameraLine(m_avg * y_bottom + c_avg, y_bottom, m_avg * y_top + c_avg, y_top,
                      int(keep.sum()))


def draw_camera_lanes(image_rgb: np.ndarray, lanes: CameraLanes,
                      config: CameraConfig | None = None, show_roi: bool = True) -> np.ndarray:
    """The image with both lines (and the ROI's outline) blended over it."""
    cfg = config or CameraConfig()
    width = cfg.line_px or max(2, round(image_rgb.shape[0] / 100))
    lines = [line.as_tuple() for line in (lanes.left, lanes.right) if line is not None]
    out = draw_segments(image_rgb, lines, cfg.line_rgb, width, OverlayStyle())
    if show_roi:
        cv2.polylines(out, [np.rint(lanes.roi_px).astype(np.int32)], True, (255, 255, 0), 1,
                      cv2.LINE_AA)
    return out
