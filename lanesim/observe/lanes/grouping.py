"""Step 6 of the bird's-eye detector: marking points grouped into lane boundaries.

Column histograms of the points near the ego's row (then nearer the top and the
bottom of the frame, for lines that do not reach the ego) give seeds, and a
sliding window per seed climbs up and down the frame band by band — the search
of the "advanced lane finding" pipelines, run on Hough points. A window goes
where its line's last two windows point, or, after a gap (dashes, a vehicle on
the paint), along the road's lean learnt from the strongest line
(:meth:`Windows.learn_drift`). Searches that ran along the same line, also
across a long gap, are joined (:func:`merge_paths`); each point then belongs to
the nearest joined path within a window's margin.
"""

from __future__ import annotations

import math

import numpy as np

from lanesim.observe.lanes.birdseye_config import BirdsEyeConfig


def group_points(points: np.ndarray, height: int, width: int, cfg: BirdsEyeConfig
                 ) -> list[np.ndarray]:
    """Indices into ``points`` of each boundary's points.

    Windows count points from per-band cumulative column histograms, so a
    window costs two look-ups whatever the number of points.
    """
    if not len(points):
        return []
    band_h = cfg.window_height_px
    n_bands = int(math.ceil(height / band_h))
    u_all = points[:, 0]
    band = np.clip((points[:, 1] // band_h).astype(int), 0, n_bands - 1)
    col = np.clip(np.rint(u_all).astype(int), 0, width - 1)
    # Histograms over the columns that hold points only: roads are narrow in the view.
    first_col = int(col.min())
    u_all = u_all - first_col
    col -= first_col
    n_cols = int(col.max()) + 1
    flat = band * n_cols + col
    counts = np.bincount(flat, minlength=n_bands * n_cols).reshape(n_bands, n_cols)
    sums = np.bincount(flat, weights=u_all, minlength=n_bands * n_cols).reshape(n_bands, n_cols)
    cum_n = np.zeros((n_bands, n_cols + 1))
    cum_s = np.zeros((n_bands, n_cols + 1))
    np.cumsum(counts, axis=1, out=cum_n[:, 1:])
    np.cumsum(sums, axis=1, out=cum_s[:, 1:])
    windows = Windows(cum_n.tolist(), cum_s.tolist(), n_cols, cfg.window_margin_px,
                       cfg.window_min_points)
    separation_px = cfg.min_separation_m / cfg.metres_per_pixel
    paths: list[list[float]] = []  # per search: window centre per band (NaN: none)
    for seed_frac in cfg.seed_rows:
        seed_v = seed_frac * height
        lo_b = max(int((seed_v - cfg.seed_band_px / 2) // band_h), 0)
        hi_b = min(int((seed_v + cfg.seed_band_px / 2) // band_h), n_bands - 1)
        found = np.array([p[lo_b:hi_b + 1] for p in paths]).ravel()
        peaks = histogram_peaks(counts[lo_b:hi_b + 1].sum(axis=0),
                                 sums[lo_b:hi_b + 1].sum(axis=0), cfg.seed_min_points,
                                 separation_px, found[~np.isnan(found)])
        for peak in peaks:
            # A leaning line crosses the peak's column in one band only: start there.
            start = windows.densest_band(peak, lo_b, hi_b)
            if start is None:
                continue
            b0, col = start
            if any(abs(p[b0] - col) < separation_px for p in paths
                   if not math.isnan(p[b0])):
                continue  # a line already found
            if not paths:
                windows.learn_drift(col, b0, cfg.max_missed_windows)
            paths.append(windows.follow(col, b0, cfg.max_missed_windows))
    if not paths:
        return []
    centres = merge_paths(np.array(paths), cfg.window_margin_px, windows.drift)
    near = np.abs(u_all[None, :] - centres[:, band])
    near = np.where(np.isnan(near), np.inf, near)
    owner = np.argmin(near, axis=0)
    owned = near[owner, np.arange(len(u_all))] <= cfg.window_margin_px
    owner = np.where(owned, owner, -1)
    return [np.flatnonzero(owner == i) for i in range(len(centres))]


def merge_paths(paths: np.ndarray, margin_px: float, drift: list[float]) -> np.ndarray:
    """Join searches that ran along the same line.

    Two paths are one line if they share a band and stay within ``margin_px`` of
    each other on every band they share — or, if they share none (a line lost
    behind a vehicle or worn paint and found again further on), if one path's
    end, carried across the gap along the road's lean (``drift``), lands within
    ``margin_px`` of the other's start. The first keeps the line, filled in with
    the second's bands.
    """
    merged: list[np.ndarray] = []
    for path in paths:
        for kept in merged:
            if same_path(kept, path, margin_px, drift):
                kept[np.isnan(kept)] = path[np.isnan(kept)]
                break
        else:
            merged.append(path.copy())
    return np.array(merged)


def same_path(a: np.ndarray, b: np.ndarray, margin_px: float, drift: list[float]) -> bool:
    shared = ~np.isnan(a) & ~np.isnan(b)
    if shared.any():
        return bool(np.all(np.abs(a[shared] - b[shared]) <= margin_px))
    in_a, in_b = np.flatnonzero(~np.isnan(a)), np.flatnonzero(~np.isnan(b))
    if not len(in_a) or not len(in_b):
        return False
    upper, lower = (a, b) if in_a[-1] < in_b[0] else (b, a)
    end = int(np.flatnonzero(~np.isnan(upper))[-1])
    start = int(np.flatnonzero(~np.isnan(lower))[0])
    if start < end:
        return False  # interleaved bands: two lines side by side, not one
    carried = upper[end] + sum(drift[end + 1:start + 1])
    return abs(carried - lower[start]) <= margin_px


class Windows:
    """Sliding windows over per-band cumulative column histograms (plain lists: tiny, hot)."""

    def __init__(self, cum_n: list[list[float]], cum_s: list[list[float]], width: int,
                 margin_px: float, min_points: int) -> None:
        self.cum_n, self.cum_s, self.width = cum_n, cum_s, width
        self.margin, self.min_points = margin_px, min_points
        self.bands = len(cum_n)
        self.drift = [0.0] * self.bands  # drift[b]: the road's sideways move from b - 1 to b

    def count(self, band: int, lo: float, hi: float) -> float:
        a = min(max(math.ceil(lo - 0.5), 0), self.width)
        b = min(max(math.floor(hi + 0.5), 0), self.width)
        return self.cum_n[band][b] - self.cum_n[band][a]

    def centroid(self, band: int, lo: float, hi: float) -> float | None:
        """Mean column of the points in columns ``[lo, hi]`` of ``band``; None if too few."""
        width = self.width
        a = math.ceil(lo - 0.5)
        a = 0 if a < 0 else width if a > width else a
        b = math.floor(hi + 0.5)
        b = 0 if b < 0 else width if b > width else b
        cum_n = self.cum_n[band]
        n = cum_n[b] - cum_n[a]
        if n < self.min_points:
            return None
        cum_s = self.cum_s[band]
        return (cum_s[b] - cum_s[a]) / n

    def densest_band(self, col: float, lo_b: int, hi_b: int) -> tuple[int, float] | None:
        """The band of ``lo_b..hi_b`` with most points around ``col``, and their centroid."""
        best = max(range(lo_b, hi_b + 1), key=lambda b: self.count(b, col - 1.5, col + 1.5))
        found = self.centroid(best, col - self.margin, col + self.margin)
        return None if found is None else (best, found)

    def learn_drift(self, col: float, b0: int, max_missed: int) -> None:
        """Follow one line (the strongest seed) and take its shape as the road's.

        Lane lines run parallel, so how that line moves sideways from band to band
        is the prior of every other window: a dashed line's window then crosses a
        gap, or a vehicle hiding the paint, along the road instead of drifting
        onto the neighbouring line. Bands the line was not found in take the
        nearest known step.
        """
        path = self.follow(col, b0, max_missed)
        known = [b for b, c in enumerate(path) if not math.isnan(c)]
        if len(known) < 2:
            return
        drift = [0.0] * self.bands
        for a, b in zip(known, known[1:], strict=False):
            for k in range(a + 1, b + 1):
                drift[k] = (path[b] - path[a]) / (b - a)
        first, last = known[0] + 1, known[-1]
        self.drift = [drift[min(max(b, first), last)] for b in range(self.bands)]

    def follow(self, col: float, b0: int, max_missed: int) -> list[float]:
        """Window centre per band of the search from ``col`` in band ``b0``, up and down."""
        path = [math.nan] * self.bands
        path[b0] = col
        for step in (-1, 1):
            history = [(b0, col)]  # the last two windows with points, newest last
            centre, missed = col, 0
            b = b0 + step
            while 0 <= b < self.bands and missed < max_missed:
                if len(history) == 2 and abs(b - history[0][0]) <= 3:
                    # This line's own last windows say where it goes (solid lines steer
                    # themselves, an on-ramp joins at its own angle) ...
                    (b1, c1), (b2, c2) = history
                    predicted = c2 + (c2 - c1) / (b2 - b1) * (b - b2)
                else:  # ... else the road's lean.
                    predicted = centre + (self.drift[b] if step > 0 else -self.drift[b + 1])
                found = self.centroid(b, predicted - self.margin, predicted + self.margin)
                if found is None:
                    centre, missed = predicted, missed + 1
                else:
                    centre, missed = found, 0
                    history = [history[-1], (b, found)]
                    path[b] = found
                b += step
        return path


def histogram_peaks(counts: np.ndarray, sums: np.ndarray, min_points: int,
                     separation_px: float, taken: np.ndarray) -> list[float]:
    """Seed columns: centroids of column-histogram peaks, strongest first.

    ``counts`` / ``sums``: points and their summed columns per column. Peaks
    closer than ``separation_px`` to a stronger one, or to a ``taken`` column
    (a line already followed), are skipped.
    """
    near = np.convolve(counts, [1, 1, 1], mode="same")  # points within ±1 px of each column
    near_sum = np.convolve(sums, [1, 1, 1], mode="same")
    left = np.concatenate([[-1], near[:-1]])
    right = np.concatenate([near[1:], [-1]])
    candidates = np.flatnonzero((near >= min_points) & (near >= left) & (near >= right))
    if len(taken) and len(candidates):
        gap = np.abs(candidates[:, None] - taken[None, :]).min(axis=1)
        candidates = candidates[gap >= separation_px - 1]
    peaks: list[float] = []
    for col in candidates[np.argsort(-near[candidates], kind="stable")]:
        centre = float(near_sum[col] / near[col])
        if all(abs(centre - p) >= separation_px for p in peaks):
            peaks.append(centre)
    return peaks
