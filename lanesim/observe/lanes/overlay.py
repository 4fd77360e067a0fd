"""Drawing lane detections over frames, blended the classic way: ``addWeighted(0.8, 1, 1)``.

The lines go onto a black layer that is added to the dimmed frame
(``frame · 0.8 + layer · 1 + 1``), so they stay bright on any background.
On bird's-eye frames the detected boundaries (magenta; dashed thinner than
solid) carry the true ones as a thin green line on top — a green core inside
the magenta where they agree, two lines where they do not — with a caption of
the detected lane, offset and confidence and, when scored, the frame's accuracy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from lanesim.observe.lanes.truth import FrameTruth
from lanesim.observe.lanes.types import LaneDetection

RGB = tuple[int, int, int]


@dataclass(frozen=True)
class OverlayStyle:
    """Colours, widths and the blend of the overlay."""

    alpha: float = 0.8
    """Weight of the frame (the classic pipeline's α)."""
    beta: float = 1.0
    """Weight of the line layer (β)."""
    gamma: float = 1.0
    """Added to every pixel (γ)."""
    detected_rgb: RGB = (255, 0, 255)
    """Detected boundaries."""
    true_rgb: RGB = (0, 255, 0)
    """True boundaries."""
    solid_px: int = 2
    """Width of a detected solid boundary (dashed ones get half, at least 1)."""
    caption: bool = True
    """Write lane index, offset, confidence (and accuracy) in the top-left corner."""


def blend(frame: np.ndarray, layer: np.ndarray, style: OverlayStyle | None = None) -> np.ndarray:
    """``cv2.addWeighted(frame, α, layer, β, γ)``: the classic pipeline's overlay."""
    style = style or OverlayStyle()
    return cv2.addWeighted(frame, style.alpha, layer, style.beta, style.gamma)


def draw_lanes(frame: np.ndarray, detection: LaneDetection | None,
               truth: FrameTruth | None = None, accuracy: float | None = None,
               style: OverlayStyle | None = None, scale: int = 1,
               remap=None) -> np.ndarray:
    """The bird's-eye frame with true (green) and detected (magenta) boundaries.

    ``scale`` enlarges the frame (nearest neighbour) before drawing, so lines and
    caption stay sharp on a picture meant for people. ``remap`` ((n, 2) pixels →
    (n, 2) pixels) moves the boundaries' points into ``frame``'s view when it is not
    the one they were detected in.
    """
    style = style or OverlayStyle()
    if scale > 1:
        frame = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    layer = np.zeros_like(frame)

    def to_scaled(px: np.ndarray) -> np.ndarray:
        # Pixel centres: frame pixel u covers scaled pixels [u·s, u·s + s).
        px = np.asarray(px, dtype=float).reshape(-1, 2)
        if remap is not None and len(px):
            px = remap(px)
        return (px + 0.5) * scale - 0.5

    if detection is not None:
        for b in detection.boundaries:
            width = max(style.solid_px // 2, 1) if b.dashed else style.solid_px
            _polyline(layer, to_scaled(b.points_px), style.detected_rgb, width * scale)
    if truth is not None:  # on top, thin: a green core inside the magenta where they agree
        for b in truth.boundaries:
            _polyline(layer, to_scaled(b.points_px), style.true_rgb, 1)
    out = blend(frame, layer, style)
    if style.caption and detection is not None:
        lane = "?" if detection.ego_lane_index is None else str(detection.ego_lane_index)
        text = (f"lane {lane}/{detection.lane_count} {detection.ego_offset_m:+.2f} m "
                f"conf {detection.confidence:.2f}")
        if accuracy is not None:
            text += f" acc {accuracy:.0%}"
        _caption(out, text)
    return out


def _polyline(layer: np.ndarray, points_px: np.ndarray, rgb: RGB, width: int) -> None:
    if len(points_px) < 2:
        return
    pts = np.rint(np.asarray(points_px) * 16).astype(np.int32)  # 4 fractional bits
    cv2.polylines(layer, [pts], False, rgb, width, cv2.LINE_AA, 4)


def _caption(image: np.ndarray, text: str) -> None:
    scale = max(image.shape[1] / 900.0, 0.3)
    org = (4, int(12 + 14 * scale))
    cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1,
                cv2.LINE_AA)


def draw_segments(image: np.ndarray, lines: Sequence[tuple[float, float, float, float]],
                  rgb: RGB, width: int, style: OverlayStyle | None = None) -> np.ndarray:
    """Lines ``(x1, y1, x2, y2)`` blended over an image the classic way."""
    layer = np.zeros_like(image)
    for x1, y1, x2, y2 in lines:
        cv2.line(layer, (round(x1), round(y1)), (round(x2), round(y2)), rgb, width, cv2.LINE_AA)
    return blend(image, layer, style)
