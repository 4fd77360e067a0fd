"""The traffic window's ghosts: vehicles outside every window, kept as parallel arrays.

:class:`Ghosts` holds them (there are hundreds); :func:`nearest_span` finds each
position's nearest window, and :func:`runs` the runs of equal keys that per-lane
work goes over. Pure numpy: :mod:`lanesim.sim.window` moves them on and puts them back.
"""

from __future__ import annotations

import numpy as np


class Ghosts:
    """Vehicles outside the window, as parallel arrays (there are hundreds of them)."""

    def __init__(self) -> None:
        self.route = np.zeros(0, int)  # index into TrafficWindow._route_list
        self.pos_m = np.zeros(0)  # along its own route
        self.speed_mps = np.zeros(0)
        self.lane = np.zeros(0, int)
        self.factor = np.zeros(0)
        self.top_mps = np.zeros(0)  # its type's top speed
        self.type_ids = np.zeros(0, object)  # str each

    def __len__(self) -> int:
        return len(self.pos_m)

    def extend(self, rows: list[tuple[int, float, float, int, float, str]],
               top_mps: dict[str, float]) -> None:
        """Add ghosts; ``top_mps`` gives each type's top speed."""
        if not rows:
            return
        route, pos, speed, lane, factor, types = zip(*rows, strict=True)
        self.top_mps = np.concatenate([self.top_mps, [top_mps[x] for x in types]])
        self.route = np.concatenate([self.route, route]).astype(int)
        self.pos_m = np.concatenate([self.pos_m, pos])
        self.speed_mps = np.concatenate([self.speed_mps, speed])
        self.lane = np.concatenate([self.lane, lane]).astype(int)
        self.factor = np.concatenate([self.factor, factor])
        self.type_ids = np.concatenate([self.type_ids, np.array(types, object)])

    def row(self, i: int) -> tuple[int, float, float, int, float, str]:
        return (int(self.route[i]), float(self.pos_m[i]), float(self.speed_mps[i]),
                int(self.lane[i]), float(self.factor[i]), self.type_ids[i])

    def keep(self, mask: np.ndarray) -> None:
        self.route, self.pos_m = self.route[mask], self.pos_m[mask]
        self.speed_mps, self.lane, self.factor = (self.speed_mps[mask], self.lane[mask],
                                                  self.factor[mask])
        self.top_mps, self.type_ids = self.top_mps[mask], self.type_ids[mask]


def nearest_span(s: np.ndarray, rears: list[float],
                  fronts: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """For each route position (NaN: none), the index of the nearest window and the
    distance to it (0 inside; NaN for NaN; inf with no window)."""
    if not rears:
        return np.zeros(len(s), int), np.full(len(s), np.inf)
    if len(rears) == 1:  # one window (a single ego, a together group): no choosing
        with np.errstate(invalid="ignore"):
            gap = np.maximum(np.maximum(rears[0] - s, s - fronts[0]), 0.0)
        return np.zeros(len(s), int), gap
    r, f = np.asarray(rears)[None, :], np.asarray(fronts)[None, :]
    with np.errstate(invalid="ignore"):
        gap = np.maximum(np.maximum(r - s[:, None], s[:, None] - f), 0.0)
    if len(s) == 0:
        return np.zeros(0, int), np.zeros(0)
    nearest = np.argmin(np.where(np.isnan(gap), np.inf, gap), axis=1)
    return nearest, gap[np.arange(len(s)), nearest]


def runs(keys: np.ndarray) -> list[tuple[int, int]]:
    """[first, last) index ranges of equal consecutive values."""
    cuts = np.flatnonzero(keys[1:] != keys[:-1]) + 1
    bounds = [0, *cuts.tolist(), len(keys)]
    return list(zip(bounds[:-1], bounds[1:], strict=True))
