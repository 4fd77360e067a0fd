"""What lane detection hands back for one frame, and the ego-lane rule it shares with the truth.

A bird's-eye frame is ego-centred and heading-up (see :mod:`lanesim.observe.render`): a
lane boundary is a near-vertical curve ``u = f(v)``. :class:`DetectedBoundary`
keeps that curve as a polynomial over the rows it was seen on (plus a short
extrapolation), sampled into image points and into ego-frame metres (``x``
ahead of the ego's centre, ``y`` to its left, ISO 8855). :class:`LaneDetection`
adds what a driver wants from it: how many lanes, which one the ego is in
(0 = rightmost, as SUMO counts) and how far the ego is from that lane's centre
(positive = left of centre, SUMO's sign).

:func:`ego_lane` is the one rule both the detector and the ground truth use to
read lane index, lane count and offset off boundaries crossing the ego's row:
walking right from the ego, every dashed boundary before the first solid one is
a lane to the ego's right; walking left likewise. A carriageway is bounded by
solid lines, so a parallel on-ramp beyond a solid line does not count.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class DetectedBoundary:
    """One detected lane boundary: ``u = polyval(coeffs, v)`` for rows ``v_min..v_max``."""

    coeffs: np.ndarray = field(repr=False)
    """Polynomial coefficients of ``u(v)`` in pixels, highest power first (``np.polyval``)."""
    v_min: float
    """First row the boundary covers (extrapolation included)."""
    v_max: float
    """Last row the boundary covers."""
    dashed: bool
    """True if the painted evidence along it is broken (an inner lane line)."""
    coverage: float
    """Fraction of the rows along it that show marking evidence (solid ≈ 1, dashed ≈ 0.3)."""
    points_px: np.ndarray = field(repr=False)
    """(n, 2) image points ``(u, v)`` sampled along the fit, one per ``sample_step_px`` rows."""
    points_m: np.ndarray = field(repr=False)
    """(n, 2) the same points in the ego frame: ``(x ahead, y left)`` in metres."""

    def u_at(self, rows: np.ndarray) -> np.ndarray:
        """Column of the boundary at each row; NaN where the boundary does not reach."""
        rows = np.asarray(rows, dtype=float)
        u = np.polyval(self.coeffs, rows)
        return np.where((rows >= self.v_min) & (rows <= self.v_max), u, np.nan)

    def angle_at(self, v: float) -> float:
        """Angle of the boundary from the frame's vertical at row ``v``, radians."""
        return math.atan(float(np.polyval(np.polyder(self.coeffs), v)))


@dataclass(frozen=True)
class LaneDetection:
    """Everything detected on one frame."""

    boundaries: tuple[DetectedBoundary, ...]
    """Detected boundaries, left to right at the ego's row."""
    lane_count: int
    """Lanes of the ego's carriageway (0 when too little was found)."""
    ego_lane_index: int | None
    """The ego's lane, 0 = rightmost; None when it cannot be told."""
    ego_offset_m: float
    """Ego centre's distance from its lane's centre, positive = left; 0 when unknown."""
    confidence: float
    """0..1: how much of the expected evidence (both ego-lane boundaries, solid edges,
    a plausible lane width) was found."""
    frame_size_px: tuple[int, int]
    """(height, width) of the frame the detection ran on."""
    metres_per_pixel: float
    """The frame's scale."""
    elapsed_ms: float = 0.0
    """Wall time of the detection."""


@dataclass(frozen=True)
class EgoLane:
    """Lane index, lane count and offset read off the boundaries at the ego's row."""

    index: int | None
    lane_count: int
    offset_m: float
    left_u: float | None
    """Column of the ego lane's left boundary at the ego row (None if not found)."""
    right_u: float | None
    """Column of the ego lane's right boundary."""
    solid_left: bool
    """A solid boundary was found on the ego's left."""
    solid_right: bool
    """A solid boundary was found on the ego's right."""


def ego_lane(crossings: Sequence[tuple[float, bool, float]], ego_u: float,
             metres_per_pixel: float) -> EgoLane:
    """The ego's lane from ``(u, dashed, angle_rad)`` of every boundary crossing the ego row.

    Lane index = dashed boundaries between the ego and the first solid one on its
    right. Without any solid boundary on the right the rightmost boundary found is
    taken as the road's edge. The offset is measured across the lane (Δu · cos
    angle), positive when the lane centre lies to the ego's right.
    """
    right = sorted((c for c in crossings if c[0] > ego_u), key=lambda c: c[0])
    left = sorted((c for c in crossings if c[0] <= ego_u), key=lambda c: -c[0])

    def lanes_beyond(side: list) -> tuple[int, bool]:
        for k, (_, dashed, _) in enumerate(side):
            if not dashed:
                return k, True
        return max(len(side) - 1, 0), False

    n_right, solid_right = lanes_beyond(right)
    n_left, solid_left = lanes_beyond(left)
    if not right or not left:  # off the road, or too little found to tell
        return EgoLane(None, 0, 0.0, left[0][0] if left else None,
                       right[0][0] if right else None, solid_left, solid_right)
    u_l, _, a_l = left[0]
    u_r, _, a_r = right[0]
    offset = ((u_l + u_r) / 2 - ego_u) * math.cos((a_l + a_r) / 2) * metres_per_pixel
    return EgoLane(n_right, n_right + n_left + 1, offset, u_l, u_r, solid_left, solid_right)
