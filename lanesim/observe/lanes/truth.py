"""Ground truth for lane detection: the network's painted boundaries, seen through the frame.

The truth comes for free: the road network knows where every lane boundary is
painted (:attr:`RoadNetwork.boundaries <lanesim.sim.network.RoadNetwork.boundaries>`,
solid at a carriageway's edge, dashed between lanes), and the renderer's own
``world_to_pixel`` says where those world points land in a frame. The network
stores one boundary per edge, so one painted line along a road is first chained
across the edges' joints (and across the short unpainted gap of a junction),
giving each line its dashed/solid flag per segment: at a lane drop the dashed
inner line becomes the solid edge of the narrower road.

Per frame, :meth:`LaneTruth.frame` projects the lines near the ego and samples
each one at fixed rows, TuSimple's ``h_samples``: the column where it crosses each
row (NaN where it is outside the frame), plus its angle there, so the scorer can
measure distances across the line rather than along the row. A line counts even
where a vehicle hides it or between dashes — as in TuSimple, the label is the
boundary, not the paint. The ego's true lane index, lane count and offset are
read off the same lines at the ego's row with :func:`~lanesim.observe.lanes.types.ego_lane`,
the rule the detector uses.

Nothing here imports SUMO: the network and the renderer are used through their
attributes (``boundaries``; ``world_to_pixel``, ``size_px``, ``metres_per_pixel``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lanesim.observe.lanes.types import EgoLane, ego_lane
from lanesim.sim.sumo import EgoState

if TYPE_CHECKING:  # type hints only: the network and the renderer load sumolib
    from lanesim.observe.render import BirdsEyeRenderer
    from lanesim.sim.network import RoadNetwork

#: Boundary pieces whose ends are this close (m) join without further checks.
_JOIN_M = 0.5


@dataclass(frozen=True)
class TrueLine:
    """One painted boundary line of the network, chained across edges."""

    points_m: np.ndarray = field(repr=False)
    """(n, 2) world metres."""
    dashed: np.ndarray = field(repr=False)
    """(n - 1,) per segment: painted dashed (True) or solid."""
    edge_ids: tuple[str, ...]
    """The edges it runs along, in order."""
    bbox: tuple[float, float, float, float]
    """(xmin, ymin, xmax, ymax) world metres."""


@dataclass(frozen=True)
class TrueBoundary:
    """One true boundary in one frame, sampled at the frame's rows."""

    u: np.ndarray = field(repr=False)
    """(R,) column at each sample row; NaN where the line is not in the frame."""
    angle_rad: np.ndarray = field(repr=False)
    """(R,) angle of the line from the frame's vertical at each row (NaN where absent)."""
    dashed: bool
    """Painted dashed over most of its visible rows."""
    points_px: np.ndarray = field(repr=False)
    """(n, 2) the projected polyline (u, v), for drawing."""

    @property
    def point_count(self) -> int:
        return int(np.count_nonzero(~np.isnan(self.u)))


@dataclass(frozen=True)
class FrameTruth:
    """The true boundaries of one frame and the ego's true lane."""

    rows: np.ndarray = field(repr=False)
    """(R,) the sample rows (pixel centres)."""
    boundaries: tuple[TrueBoundary, ...]
    ego: EgoLane
    frame_size_px: tuple[int, int]
    metres_per_pixel: float

    @property
    def ego_lane_index(self) -> int | None:
        return self.ego.index

    @property
    def ego_offset_m(self) -> float:
        return self.ego.offset_m

    @property
    def lane_count(self) -> int:
        return self.ego.lane_count


def sample_rows(height_px: int, row_step_px: int) -> np.ndarray:
    """TuSimple-style sample rows: every ``row_step_px`` rows, centred in the frame."""
    start = (height_px - 1 - row_step_px * ((height_px - 1) // row_step_px)) / 2
    return np.arange(start, height_px, row_step_px, dtype=float)


def chain_boundaries(network: RoadNetwork, max_gap_m: float = 10.0,
                     max_lateral_m: float = 0.3) -> list[TrueLine]:
    """Join the network's per-edge boundaries into continuous painted lines.

    A boundary continues into another if the next one starts within ``_JOIN_M`` of
    its end, or — across a junction's unpainted gap — within ``max_gap_m`` ahead
    and ``max_lateral_m`` sideways of its end along its direction, heading the same
    way. Each end joins at most once, nearest first.
    """
    pieces = [b for b in network.boundaries if len(b.points) >= 2
              and np.linalg.norm(np.diff(b.points, axis=0), axis=1).sum() > 1e-3]
    candidates: list[tuple[float, int, int]] = []
    for i, a in enumerate(pieces):
        end, end_dir = a.points[-1], _unit(a.points[-1] - a.points[-2])
        for j, b in enumerate(pieces):
            if i == j:
                continue
            gap = b.points[0] - end
            dist = float(np.hypot(*gap))
            if dist > max_gap_m + _JOIN_M:
                continue
            if dist > _JOIN_M:
                start_dir = _unit(b.points[1] - b.points[0])
                ahead = float(gap @ end_dir)
                lateral = abs(float(gap[0] * end_dir[1] - gap[1] * end_dir[0]))
                if ahead <= 0 or lateral > max_lateral_m or float(end_dir @ start_dir) < 0.99:
                    continue
            candidates.append((dist, i, j))
    successor: dict[int, int] = {}
    predecessor: dict[int, int] = {}
    for _, i, j in sorted(candidates):
        if i not in successor and j not in predecessor:
            successor[i], predecessor[j] = j, i
    lines: list[TrueLine] = []
    seen: set[int] = set()
    for start in range(len(pieces)):
        if start in predecessor or start in seen:
            continue
        lines.append(_chain_from(start, pieces, successor, seen))
    for start in range(len(pieces)):  # closed loops (a ring road): start anywhere
        if start not in seen:
            lines.append(_chain_from(start, pieces, successor, seen))
    return lines


def _chain_from(start: int, pieces, successor: dict[int, int], seen: set[int]) -> TrueLine:
    points, dashed, edges = [], [], []
    k: int | None = start
    while k is not None and k not in seen:
        seen.add(k)
        piece = pieces[k]
        if points:  # the joint (or the junction gap) between two pieces
            dashed.append(bool(piece.dashed))
        points.append(piece.points)
        dashed.extend([bool(piece.dashed)] * (len(piece.points) - 1))
        edges.append(piece.edge_id)
        k = successor.get(k)
    pts = np.concatenate(points)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return TrueLine(pts, np.asarray(dashed, dtype=bool), tuple(edges),
                    (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.hypot(*v)), 1e-9)


class LaneTruth:
    """The network's painted lines, projected into frames on demand (see the module doc)."""

    def __init__(self, network: RoadNetwork, row_step_px: int = 8) -> None:
        self.lines = chain_boundaries(network)
        self.row_step_px = int(row_step_px)
        self._boxes = np.array([line.bbox for line in self.lines]) if self.lines \
            else np.zeros((0, 4))

    def frame(self, renderer: BirdsEyeRenderer, ego: EgoState) -> FrameTruth:
        """The true boundaries in the frame ``renderer`` draws for ``ego``."""
        size = int(renderer.size_px)
        mpp = float(renderer.metres_per_pixel)
        rows = sample_rows(size, self.row_step_px)
        cx, cy = ego.centre_m
        reach = size * mpp * math.sqrt(0.5) + 1.0  # the view's half diagonal
        b = self._boxes
        near = np.flatnonzero((b[:, 0] <= cx + reach) & (b[:, 2] >= cx - reach)
                              & (b[:, 1] <= cy + reach) & (b[:, 3] >= cy - reach))
        ego_v = ego_u = size / 2  # the ego's centre (render.py's convention)
        boundaries: list[TrueBoundary] = []
        crossings: list[tuple[float, bool, float]] = []
        for i in near:
            line = self.lines[i]
            px = renderer.world_to_pixel(line.points_m, ego)
            u, angle, dashed = _cross_rows(px, line.dashed, rows)
            inside = (u >= -0.5) & (u <= size - 0.5)
            u = np.where(inside, u, np.nan)
            angle = np.where(inside, angle, np.nan)
            if np.any(inside):
                boundaries.append(TrueBoundary(u, angle, bool(dashed[inside].mean() > 0.5), px))
            cu, ca, cd = _cross_rows(px, line.dashed, np.array([ego_v]))
            if not np.isnan(cu[0]):
                crossings.append((float(cu[0]), bool(cd[0]), float(ca[0])))
        ego = ego_lane(crossings, ego_u, mpp)
        return FrameTruth(rows, tuple(boundaries), ego, (size, size), mpp)


def _cross_rows(px: np.ndarray, seg_dashed: np.ndarray, rows: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column, angle and dashed flag where a pixel polyline first crosses each row.

    A segment covers the rows in ``[min(v0, v1), max(v0, v1))`` (half-open, so a
    vertex shared by two segments is counted once); rows it never crosses are NaN.
    """
    u0, v0 = px[:-1, 0], px[:-1, 1]
    du, dv = px[1:, 0] - u0, px[1:, 1] - v0
    lo, hi = np.minimum(v0, v0 + dv), np.maximum(v0, v0 + dv)
    r = rows[:, None]
    covers = (r >= lo) & (r < hi) & (np.abs(dv) > 1e-9)
    first = np.argmax(covers, axis=1)
    found = covers[np.arange(len(rows)), first]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rows - v0[first]) / dv[first]
    u = np.where(found, u0[first] + t * du[first], np.nan)
    angle = np.where(found, np.arctan2(du[first], dv[first]), np.nan)
    # A line drawn bottom-up (dv < 0) has the same angle from the vertical as top-down.
    angle = np.where(angle > math.pi / 2, angle - math.pi, angle)
    angle = np.where(angle < -math.pi / 2, angle + math.pi, angle)
    return u, angle, np.where(found, seg_dashed[first], False)
