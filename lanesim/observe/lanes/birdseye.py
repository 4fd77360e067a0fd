"""Lane boundaries found on a bird's-eye frame with the classic pipeline, then fitted as curves.

The classic pipeline, in order, every number in :class:`BirdsEyeConfig`:

1. **grayscale** (OpenCV's luma) and **Gaussian blur** 5×5;
2. **Canny** (50, 150);
3. **region of interest**: a polygon (the whole frame by default) minus the
   ego's own rectangle, whose sides would read as lane lines;
4. **marking filter**: an edge is kept only just left of a thin bright ridge — a
   pixel brighter than both pixels ``ridge_offset_px`` to its left and right.
   Paint is narrower than that; a car's side, a shadow's edge or the road's
   edge is a one-sided step and drops out. One edge (the paint's left side)
   places a line as well as two and halves the Hough work
   (``both_paint_edges`` keeps both; ``marking_filter = False`` is the bare seed);
5. **probabilistic Hough** (ρ 2 px, θ 1°), keeping segments within
   ``max_angle_deg`` of the frame's vertical: the frame is heading-up, so the
   road runs up it. Each segment is moved sideways onto the paint's centre
   (its brightest pixel, to a fraction of a pixel);
6. **grouping** (:mod:`~lanesim.observe.lanes.grouping`): the segments are sampled into
   points one row apart; column histograms of the points near the ego's row
   (then nearer the top and bottom, for lines that do not reach the ego) give
   seeds, and a sliding window per seed climbs up and down the frame band by
   band — the search of the "advanced lane finding" pipelines, run on Hough
   points. A window goes where its line's last two windows point, or, after a
   gap (dashes, a vehicle on the paint), along the road's lean learnt from the
   strongest line. Searches that ran along the same line, also across a long
   gap, are joined;
7. **fit**: each group's ``u(v)``: the best-supported line gets its own
   polynomial (quadratic; a straight line when short), refitted on the points
   within ``inlier_px`` — a quadratic follows the bundled roads' 400 m curves
   to a few centimetres over the 100 m view. Every other line takes that shape
   shifted sideways when it explains its points (lane lines are parallel: a few
   worn dashes cannot tilt their line), else its own polynomial (an on-ramp);
8. **read-out**: solid or dashed from how many rows show paint, lane index and
   offset from the boundaries at the ego's row (:func:`~lanesim.observe.lanes.types.ego_lane`),
   and a confidence.

The overlay (:mod:`lanesim.observe.lanes.overlay`) blends the result with the frame
with ``addWeighted(0.8, 1, 1)`` as the classic pipeline does. Pure numpy/OpenCV.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from lanesim.core.errors import LanesimError
from lanesim.observe.lanes.birdseye_config import BirdsEyeConfig
from lanesim.observe.lanes.frontend import (
    blurred_gray,
    hough_segments,
    roi_mask,
    roi_polygon_px,
)
from lanesim.observe.lanes.grouping import group_points
from lanesim.observe.lanes.types import DetectedBoundary, LaneDetection, ego_lane


class BirdsEyeDetector:
    """Finds lane boundaries on ego-centred heading-up frames (see the module doc)."""

    def __init__(self, config: BirdsEyeConfig | None = None) -> None:
        self.config = config or BirdsEyeConfig()
        self._roi_cache: dict[tuple[int, int], np.ndarray] = {}
        k = self.config.ridge_offset_px
        self._sides = np.zeros((1, 2 * k + 1), np.uint8)
        self._sides[0, [0, -1]] = 1
        if self.config.both_paint_edges:  # edges up to 2 px either side of paint
            self._dilate, self._anchor = np.ones((1, 5), np.uint8), (2, 0)
        else:  # edges up to 3 px left of paint
            self._dilate, self._anchor = np.ones((1, 4), np.uint8), (0, 0)

    def detect(self, frame: np.ndarray) -> LaneDetection:
        """Detect the lane boundaries of one RGB (or grayscale) frame."""
        start = time.perf_counter()
        cfg = self.config
        if frame.ndim != 2 and not (frame.ndim == 3 and frame.shape[2] == 3):
            raise LanesimError("lane detection", f"frame of shape {frame.shape}",
                               "give an RGB (H, W, 3) or grayscale (H, W) uint8 image")
        height, width = frame.shape[:2]
        points = self.marking_points(frame)
        groups = group_points(points, height, width, cfg)
        boundaries = self._fit_all(points, groups, height, width)
        ego_u, ego_v = width / 2, height / 2
        # Column of each boundary at the ego's row (or at its end nearest to it).
        at_ego = [_horner(b.coeffs, min(max(ego_v, b.v_min), b.v_max)) for b in boundaries]
        crossing = [b.v_min <= ego_v <= b.v_max for b in boundaries]
        lane = ego_lane([(u, b.dashed, b.angle_at(ego_v))
                         for u, b, c in zip(at_ego, boundaries, crossing, strict=True) if c],
                        ego_u, cfg.metres_per_pixel)
        confidence = self._confidence(lane, boundaries, at_ego, crossing)
        order = np.argsort(at_ego)
        return LaneDetection(
            boundaries=tuple(boundaries[i] for i in order), lane_count=lane.lane_count,
            ego_lane_index=lane.index, ego_offset_m=lane.offset_m, confidence=confidence,
            frame_size_px=(height, width), metres_per_pixel=cfg.metres_per_pixel,
            elapsed_ms=(time.perf_counter() - start) * 1000)

    # -- steps 1-5: pixels → Hough segments → points --------------------------

    def edges(self, frame: np.ndarray, blurred: np.ndarray | None = None) -> np.ndarray:
        """Steps 1-4: the Canny edges inside the ROI (and next to paint, if filtered)."""
        cfg = self.config
        if blurred is None:
            blurred = self._blurred(frame)
        edges = cv2.Canny(blurred, cfg.canny_low, cfg.canny_high)
        edges &= self._roi_mask(blurred.shape)
        if cfg.marking_filter:
            edges &= self._ridge_gate(blurred)
        return edges

    def segments(self, frame: np.ndarray, blurred: np.ndarray | None = None) -> np.ndarray:
        """Step 5: (n, 4) Hough segments ``u1, v1, u2, v2`` leaning no more than allowed."""
        cfg = self.config
        seg = hough_segments(self.edges(frame, blurred), cfg, cfg.hough_min_line_length_px,
                             cfg.hough_max_line_gap_px)
        du, dv = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
        steep = np.abs(du) <= np.abs(dv) * math.tan(math.radians(cfg.max_angle_deg))
        return seg[steep]

    def marking_points(self, frame: np.ndarray) -> np.ndarray:
        """(n, 2) points ``(u, v)`` on the paint's centre line, one row apart along each segment.

        Canny puts one edge on each side of a painted line, a few pixels apart.
        Each segment moves sideways onto the brightest pixel within ``snap_px``
        on its bright side (looked up at its middle), so both edges of one line
        fall on its centre and group as one boundary.
        """
        blurred = self._blurred(frame)
        seg = self.segments(frame, blurred).astype(float)
        if not len(seg):
            return np.zeros((0, 2))
        seg[:, [0, 2]] += self._snap_offsets(seg, blurred)[:, None]
        dv = seg[:, 3] - seg[:, 1]
        n = np.abs(dv).astype(int) + 1
        which = np.repeat(np.arange(len(seg)), n)
        first = np.concatenate([[0], np.cumsum(n)[:-1]])
        t = (np.arange(len(which)) - first[which]) / np.maximum(n[which] - 1, 1)
        s = seg[which]
        return np.stack([s[:, 0] + t * (s[:, 2] - s[:, 0]),
                         s[:, 1] + t * (s[:, 3] - s[:, 1])], axis=1)

    def _snap_offsets(self, seg: np.ndarray, blurred: np.ndarray) -> np.ndarray:
        """Sideways shift of each segment onto the paint's centre on its bright side.

        The brightest pixel within ``snap_px`` on the bright side, refined to a
        fraction of a pixel by a parabola through it and its two neighbours.
        """
        height, width = blurred.shape
        row = np.clip(np.rint((seg[:, 1] + seg[:, 3]) / 2).astype(int), 0, height - 1)
        col = np.clip(np.rint((seg[:, 0] + seg[:, 2]) / 2).astype(int), 0, width - 1)
        left = blurred[row, np.clip(col - 2, 0, width - 1)].astype(int)
        right = blurred[row, np.clip(col + 2, 0, width - 1)].astype(int)
        step = np.where(right >= left, 1, -1)
        look = np.clip(col[:, None] + step[:, None] * np.arange(self.config.snap_px + 1),
                       0, width - 1)
        peak = col + step * np.argmax(blurred[row[:, None], look], axis=1)
        c = blurred[row, peak].astype(float)
        a = blurred[row, np.clip(peak - 1, 0, width - 1)].astype(float)
        b = blurred[row, np.clip(peak + 1, 0, width - 1)].astype(float)
        curvature = a - 2 * c + b
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = np.where(curvature < 0, 0.5 * (a - b) / curvature, 0.0)
        return peak + np.clip(fraction, -0.5, 0.5) - (seg[:, 0] + seg[:, 2]) / 2

    def _blurred(self, frame: np.ndarray) -> np.ndarray:
        return blurred_gray(frame, self.config.blur_kernel_px)

    def _roi_mask(self, shape: tuple[int, int]) -> np.ndarray:
        mask = self._roi_cache.get(shape)
        if mask is None:
            cfg = self.config
            height, width = shape
            mask = roi_mask(shape, roi_polygon_px(width, height, cfg.roi))
            length_m, width_m = cfg.ego_mask_m
            if length_m > 0 and width_m > 0:
                hl = length_m / 2 / cfg.metres_per_pixel
                hw = width_m / 2 / cfg.metres_per_pixel
                u0, v0 = width / 2, height / 2
                mask[max(int(v0 - hl), 0):int(math.ceil(v0 + hl)) + 1,
                     max(int(u0 - hw), 0):int(math.ceil(u0 + hw)) + 1] = 0
            self._roi_cache[shape] = mask
        return mask

    def _ridge_gate(self, blurred: np.ndarray) -> np.ndarray:
        """255 next to a pixel brighter than both pixels ``ridge_offset_px`` to its sides."""
        cfg = self.config
        # max(b[u - k], b[u + k]) in one call: a dilation whose kernel is its two ends.
        side = cv2.dilate(blurred, self._sides, borderType=cv2.BORDER_CONSTANT, borderValue=255)
        _, ridge = cv2.threshold(cv2.subtract(blurred, side), cfg.ridge_min_gray - 1, 255,
                                 cv2.THRESH_BINARY)
        return cv2.dilate(ridge, self._dilate, anchor=self._anchor)

    # -- steps 7-8: fits and read-out -----------------------------------------

    def _fit_all(self, points: np.ndarray, groups: list[np.ndarray], height: int, width: int
                 ) -> list[DetectedBoundary]:
        """Fit every group, the best-supported first; its shape is the road's."""
        cfg = self.config
        groups = sorted((g for g in groups if len(g) >= 2 * cfg.window_min_points),
                        key=len, reverse=True)
        fitted: list[tuple[DetectedBoundary, int]] = []
        road: np.ndarray | None = None
        for idx in groups:
            fit = self._fit_one(points[idx], height, width, road)
            if fit is not None:
                fitted.append(fit)
                if road is None:
                    road = fit[0].coeffs
        return _drop_duplicates(fitted, height, cfg.duplicate_px) if fitted else []

    def _fit_one(self, pts: np.ndarray, height: int, width: int, road: np.ndarray | None
                 ) -> tuple[DetectedBoundary, int] | None:
        """Fit one group: its own polynomial, or the road's shape shifted sideways.

        Lane lines run parallel. A group is fitted with the best-supported line's
        shape (``road``) moved sideways whenever that explains its points nearly as
        well as its own fit (``parallel_share``): a few worn dashes then cannot
        tilt or bend their line, and it extrapolates along the road. A line that
        really runs its own way (an on-ramp) keeps its own fit.
        """
        cfg = self.config
        u, v = pts[:, 0], pts[:, 1]
        span = float(v.max() - v.min())
        if span * cfg.metres_per_pixel < cfg.min_length_m:
            return None
        coeffs = inliers = None
        if road is not None:
            shape = np.polyval(road, v)
            near = np.abs(shape + float(np.median(u - shape)) - u) <= cfg.inlier_px
            parallel = road.copy()
            parallel[-1] += float(np.mean(u[near] - shape[near])) if near.any() else 0.0
            if np.count_nonzero(near) >= cfg.parallel_share * len(u):
                coeffs, inliers = parallel, near  # explains (nearly) every point: done
        if coeffs is None:
            degree = cfg.poly_degree if span >= cfg.straight_below_px else 1
            coeffs = _polyfit(v, u, degree, height / 2)
            inliers = np.abs(np.polyval(coeffs, v) - u) <= cfg.inlier_px
            kept = int(np.count_nonzero(inliers))
            if max(degree + 1, len(u) // 3) <= kept < len(u):
                coeffs = _polyfit(v[inliers], u[inliers], degree, height / 2)
                inliers = np.abs(np.polyval(coeffs, v) - u) <= cfg.inlier_px
                kept = int(np.count_nonzero(inliers))
            if road is not None and np.count_nonzero(near) >= cfg.parallel_share * kept:
                coeffs, inliers = parallel, near
        u, v = u[inliers], v[inliers]
        if len(v) < 2 * cfg.window_min_points:
            return None
        rows_with_paint = np.count_nonzero(np.bincount(np.rint(v).astype(int)))
        v_lo, v_hi = float(v.min()), float(v.max())
        coverage = rows_with_paint / (v_hi - v_lo + 1)
        v_lo = max(v_lo - cfg.extrapolate_px, 0.0)
        v_hi = min(v_hi + cfg.extrapolate_px, height - 1.0)
        rows = np.arange(v_lo, v_hi + 1e-9, cfg.sample_step_px)
        if rows[-1] < v_hi:
            rows = np.append(rows, v_hi)
        cols = np.polyval(coeffs, rows)
        px = np.stack([cols, rows], axis=1)
        mpp = cfg.metres_per_pixel
        metres = np.stack([(height / 2 - rows) * mpp, (width / 2 - cols) * mpp], axis=1)
        boundary = DetectedBoundary(coeffs=coeffs, v_min=v_lo, v_max=v_hi,
                                    dashed=coverage < cfg.solid_coverage, coverage=coverage,
                                    points_px=px, points_m=metres)
        return boundary, int(len(u))

    def _confidence(self, lane, boundaries: list[DetectedBoundary], at_ego: list[float],
                    crossing: list[bool]) -> float:
        """Paint found along the ego lane's two boundaries × plausible width × solid edges."""
        cfg = self.config
        if lane.index is None or lane.left_u is None or lane.right_u is None:
            return 0.0
        near = {u: b for u, b, c in zip(at_ego, boundaries, crossing, strict=True) if c}
        evidence = []
        for u in (lane.left_u, lane.right_u):
            b = near.get(u)
            expected = cfg.dashed_coverage if b is not None and b.dashed else 1.0
            evidence.append(min(b.coverage / expected, 1.0) if b is not None else 0.0)
        width_m = (lane.right_u - lane.left_u) * cfg.metres_per_pixel
        lo, hi = cfg.lane_width_m
        plausible = 1.0 if lo <= width_m <= hi else 0.3
        edges = 1.0 if lane.solid_left and lane.solid_right else 0.7
        return float(np.mean(evidence) * plausible * edges)


def _polyfit(v: np.ndarray, u: np.ndarray, degree: int, v_centre: float) -> np.ndarray:
    """Least-squares ``u(v)`` coefficients in ``v`` (highest power first, as ``np.polyval``).

    Normal equations on ``v - v_centre`` (for conditioning) from power sums,
    solved in plain Python — a few microseconds for these 2×2 to 4×4 systems,
    against np.polyfit's SVD — then expanded back to powers of ``v``.
    """
    x = v - v_centre
    n = degree + 1
    power = np.ones_like(x)
    sums, rhs = [float(len(x))], [float(u.sum())]
    for k in range(1, 2 * degree + 1):
        power = power * x
        sums.append(float(power.sum()))
        if k <= degree:
            rhs.append(float(power @ u))
    rows = [[sums[i + j] for j in range(n)] + [rhs[i]] for i in range(n)]
    for i in range(n):  # Gauss-Jordan with partial pivoting
        pivot = max(range(i, n), key=lambda r: abs(rows[r][i]))
        rows[i], rows[pivot] = rows[pivot], rows[i]
        if abs(rows[i][i]) < 1e-12:
            raise np.linalg.LinAlgError("singular fit")
        for r in range(n):
            if r != i:
                f = rows[r][i] / rows[i][i]
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[i], strict=True)]
    c = [rows[i][n] / rows[i][i] for i in range(n)]  # lowest power first, in x
    out = [0.0] * n
    for k, ck in enumerate(c):  # (v - vc)^k = Σ_j C(k, j) v^j (-vc)^(k-j)
        for j in range(k + 1):
            out[j] += ck * math.comb(k, j) * (-v_centre) ** (k - j)
    return np.array(out[::-1])


def _horner(coeffs: np.ndarray, x: float) -> float:
    """``np.polyval`` for one number, without numpy's per-call overhead."""
    out = 0.0
    for c in coeffs.tolist():
        out = out * x + c
    return out


#: Rows at which two fits are compared for duplicates; fixed (not ``sample_step_px``)
#: so that the output sampling does not change which boundaries are kept.
_DUPLICATE_ROW_STEP_PX = 8.0


def _drop_duplicates(fitted: list[tuple[DetectedBoundary, int]], height: int,
                     tolerance_px: float) -> list[DetectedBoundary]:
    """Strongest first, drop fits within ``tolerance_px`` of a kept one: the mean
    distance over the rows both reach, compared every ``_DUPLICATE_ROW_STEP_PX`` rows."""
    fitted = sorted(fitted, key=lambda f: -f[1])
    rows = np.arange(0.0, height, _DUPLICATE_ROW_STEP_PX)
    cols = np.array([b.u_at(rows) for b, _ in fitted])
    diff = np.abs(cols[:, None, :] - cols[None, :, :])
    shared = ~np.isnan(diff)
    count = shared.sum(axis=2)
    mean = np.where(shared, diff, 0.0).sum(axis=2) / np.maximum(count, 1)
    same = (count >= 2) & (mean < tolerance_px)
    kept: list[int] = []
    for i in range(len(fitted)):
        if not any(same[i, j] for j in kept):
            kept.append(i)
    return [fitted[i][0] for i in kept]
