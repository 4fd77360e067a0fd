"""The classic pipeline's front end, shared by the bird's-eye and the forward-camera detectors.

Grayscale → Gaussian blur → Canny → region of interest → probabilistic Hough,
as the original design wrote it. :class:`FrontEndConfig` holds the parameters both
detectors take (each sets its own defaults), with their rules;
:func:`blurred_gray`, :func:`roi_polygon_px`, :func:`roi_mask` and
:func:`hough_segments` are the steps. What each detector does with the segments
(paint filter and sliding windows; left/right averaging) stays in its module.
Pure numpy/OpenCV.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from lanesim.core.config import check, option


def _odd(value: int) -> bool:
    return value % 2 == 1


def _polygon(vertices: tuple) -> bool:
    return len(vertices) >= 3


@dataclass(frozen=True)
class FrontEndConfig:
    """Blur, Canny, region of interest and Hough parameters (a detector's config extends it,
    changing defaults with :func:`~lanesim.core.config.redefault`)."""

    blur_kernel_px: int = option(5, min=1, rule=(_odd, "an odd number"),
                                 doc="Gaussian blur kernel side (odd).")
    canny_low: float = option(50.0, min=0.0, min_open=True,
                              doc="Canny hysteresis: lower threshold.")
    canny_high: float = option(150.0, min="canny_low", doc="Canny hysteresis: upper threshold.")
    roi: tuple[tuple[float, float], ...] = option(
        ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)),
        rule=(_polygon, "a polygon of at least 3 vertices"),
        doc="Region of interest: polygon vertices as fractions (u / W, v / H) of the frame.")
    hough_rho_px: float = option(2.0, doc="Hough distance resolution.")
    hough_theta_rad: float = option(math.pi / 180, doc="Hough angle resolution.")
    hough_threshold: int = option(6, min=1, doc="Hough accumulator votes a segment needs.")

    #: How errors name this config.
    _where = "lane detection config"

    def __post_init__(self) -> None:
        check(self, self._where)


def blurred_gray(frame: np.ndarray, kernel_px: int) -> np.ndarray:
    """OpenCV's luma of an RGB frame (a gray one as it is), Gaussian-blurred."""
    gray = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) if frame.ndim == 3 else frame
    return cv2.GaussianBlur(gray, (kernel_px, kernel_px), 0)


def roi_polygon_px(width: int, height: int, roi: Sequence[tuple[float, float]]) -> np.ndarray:
    """ROI vertices in pixels from fractions of the image size."""
    return np.array([(x * (width - 1), y * (height - 1)) for x, y in roi], dtype=float)


def roi_mask(shape: tuple[int, ...], polygon_px: np.ndarray) -> np.ndarray:
    """uint8 mask of ``shape``: 255 inside the polygon, 0 outside."""
    mask = np.zeros(shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.rint(polygon_px).astype(np.int32)], 255)
    return mask


def hough_segments(edges: np.ndarray, cfg: FrontEndConfig, min_length_px: int,
                   max_gap_px: int) -> np.ndarray:
    """(n, 4) int32 probabilistic-Hough segments ``x1, y1, x2, y2`` of an edge image."""
    found = cv2.HoughLinesP(edges, cfg.hough_rho_px, cfg.hough_theta_rad, cfg.hough_threshold,
                            minLineLength=min_length_px, maxLineGap=max_gap_px)
    return np.zeros((0, 4), np.int32) if found is None else found.reshape(-1, 4)
