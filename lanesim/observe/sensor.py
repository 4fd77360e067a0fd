"""The 360-ray occupancy sensor: how far the ego can see in every direction.

:class:`RaySensor` casts ``rays`` rays from the ego's centre, ray *i* pointing
``i · 360/rays`` degrees clockwise from the ego's heading, and reports for each
the distance to the first obstacle divided by ``range_m`` (1 = nothing within
range). Obstacles are the other vehicles as oriented rectangles and, when
``road_edges`` is on, the network's solid (outer) lane boundaries. Everything
is one vectorised rays × segments intersection in the ego's frame; per vehicle
only the faces turned towards the ego take part, since a ray from outside a
convex body enters it through one of those. Road-edge segments are culled per
grid cell around the ego once and cached. Pure numpy: no SUMO.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from lanesim.core.config import check, option
from lanesim.core.errors import LanesimError
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import EgoState, Neighbours

#: Road-edge candidate lists are kept for this many grid cells (LRU).
_MAX_CACHED_CELLS = 4096
#: (ahead, right) signs of a rectangle's corners: front-left, front-right, rear-right, rear-left.
_CORNER_SIGNS = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])
_NEXT_CORNER = np.array([1, 2, 3, 0])
_AHEAD_SIGNS, _RIGHT_SIGNS = _CORNER_SIGNS[None, :, 0, None], _CORNER_SIGNS[None, :, 1, None]


@dataclass(frozen=True)
class SensorConfig:
    """What :class:`RaySensor` takes, with its rules (the defaults are its defaults)."""

    rays: int = option(360, min=1, doc="rays, evenly spaced clockwise from the ego's heading")
    range_m: float = option(100.0, min=0.0, min_open=True,
                            doc="ray length; a reading is the distance ÷ this")
    road_edges: bool = option(False, doc="rays also stop at the network's solid (outer) lane "
                              "boundaries")

    def __post_init__(self) -> None:
        check(self, "sensor")


class RaySensor:
    """Distances to the nearest obstacle along ``rays`` evenly spaced rays, ÷ ``range_m``."""

    def __init__(self, rays: int = SensorConfig.rays, range_m: float = SensorConfig.range_m,
                 road_edges: bool = SensorConfig.road_edges,
                 network: RoadNetwork | None = None) -> None:
        config = SensorConfig(rays=rays, range_m=range_m, road_edges=road_edges)  # checks them
        if road_edges and network is None:
            raise LanesimError("sensor: road_edges", "road edges need the network",
                               "pass network=RoadNetwork(...) to RaySensor")
        self.rays = int(config.rays)
        self.range_m = float(config.range_m)
        self.road_edges = config.road_edges
        # Ray directions in the ego frame (x = right, y = ahead): i steps clockwise.
        ray_rad = np.radians(np.arange(self.rays) * (360.0 / self.rays))
        # float32 for the rays × segments work: coordinates are ego-relative (≤ a few
        # hundred metres), so its 1e-5 m resolution is ample, and it is twice as fast.
        self._ray_dirs_t = np.stack([np.sin(ray_rad), np.cos(ray_rad)]).astype(np.float32)
        self._free = np.ones(self.rays, dtype=np.float32)
        self._fetched: dict[tuple[int, int], tuple] = {}  # prefetch(): readings to come
        self._edge_a = self._edge_b = np.zeros((0, 2))
        self._cells: OrderedDict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = OrderedDict()
        # Cells a quarter of the range wide: candidates within range plus half a
        # cell diagonal of the cell's centre cover every ego position in the cell.
        self._cell_m = self.range_m / 4
        if self.road_edges:
            self._edge_a, self._edge_b = _solid_segments(network)

    @property
    def shape(self) -> tuple[int]:
        return (self.rays,)

    def read(self, ego: EgoState, neighbours: Neighbours | None = None) -> np.ndarray:
        """float32 (rays,) in [0, 1]: first-obstacle distance from the ego's centre ÷ range.

        All zeros if the ego's centre lies inside another vehicle (a collision).
        """
        fetched = self._fetched.pop((id(ego), id(neighbours)), None)
        if fetched is not None and fetched[0] is ego and fetched[1] is neighbours:
            return fetched[2]
        ox, oy = ego.centre_m
        heading = math.radians(ego.angle_deg)
        sin, cos = math.sin(heading), math.cos(heading)
        starts, edges = [], []  # segment start points and vectors, ego frame

        if neighbours is not None and len(neighbours):
            faces = self._vehicle_faces(neighbours, ox, oy, sin, cos)
            if faces is None:
                return np.zeros(self.rays, dtype=np.float32)
            starts.append(faces[0])
            edges.append(faces[1])
        if self.road_edges:
            a, b = self._edge_candidates(ox, oy)
            if len(a):
                a_ego = _to_ego(a, ox, oy, sin, cos)
                starts.append(a_ego)
                edges.append(_to_ego(b, ox, oy, sin, cos) - a_ego)
        if not starts:
            return self._free.copy()
        a = np.concatenate(starts) if len(starts) > 1 else starts[0]
        e = np.concatenate(edges) if len(edges) > 1 else edges[0]
        if len(a) == 0:
            return self._free.copy()
        return self._cast(a, e)

    def prefetch(self, pairs: list[tuple[EgoState, Neighbours]]) -> None:
        """Read for many egos at once (one SUMO with many egos): the next :meth:`read`
        of each (ego, neighbours) pair, the very objects, returns its reading from here.

        One vectorised pass over every ego's vehicles and one rays × segments cast for
        all, instead of a few dozen small numpy calls per ego; the readings equal
        :meth:`read`'s. Readings not taken are dropped at the next prefetch.
        """
        self._fetched = {}
        if not pairs:
            return
        for (ego, nb), reading in zip(pairs, self._read_many(pairs), strict=True):
            self._fetched[id(ego), id(nb)] = (ego, nb, reading)

    def _read_many(self, pairs: list[tuple[EgoState, Neighbours]]) -> list[np.ndarray]:
        egos = [ego for ego, _ in pairs]
        ox = np.array([e.centre_m[0] for e in egos])
        oy = np.array([e.centre_m[1] for e in egos])
        heading = [math.radians(e.angle_deg) for e in egos]  # as read(): math, not numpy
        sin = np.array([math.sin(h) for h in heading])
        cos = np.array([math.cos(h) for h in heading])
        counts = np.array([0 if nb is None else len(nb) for _, nb in pairs])
        owner = np.repeat(np.arange(len(pairs)), counts)
        segments: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in pairs]
        inside = np.zeros(len(pairs), bool)
        if owner.size:
            present = [nb for _, nb in pairs if nb is not None and len(nb)]
            cat = _concat_neighbours(present)
            starts, edges, seg_owner, inside = self._faces_many(cat, owner, ox, oy, sin, cos,
                                                                len(pairs))
            bounds = np.searchsorted(seg_owner, np.arange(len(pairs) + 1))
            for i in range(len(pairs)):
                if bounds[i + 1] > bounds[i]:
                    segments[i].append((starts[bounds[i]:bounds[i + 1]],
                                        edges[bounds[i]:bounds[i + 1]]))
        if self.road_edges:
            for i, (a_ego, e_ego) in enumerate(self._edges_many(ox, oy, sin, cos)):
                if len(a_ego):
                    segments[i].append((a_ego, e_ego))
        out: list[np.ndarray | None] = [None] * len(pairs)
        rows, cut = [], [0]
        for i, parts in enumerate(segments):
            if inside[i]:
                out[i] = np.zeros(self.rays, dtype=np.float32)
            elif not parts:
                out[i] = self._free.copy()
            else:
                rows += parts
                cut.append(cut[-1] + sum(len(p[0]) for p in parts))
        if rows:
            a = np.concatenate([p[0] for p in rows])
            e = np.concatenate([p[1] for p in rows])
            readings = self._cast(a, e, np.asarray(cut[:-1]))
            k = 0
            for i in range(len(pairs)):
                if out[i] is None:
                    out[i] = readings[k]
                    k += 1
        return out

    def _edges_many(self, ox: np.ndarray, oy: np.ndarray, sin: np.ndarray,
                    cos: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Each ego's road-edge segments in its own frame (starts, edge vectors), for all
        egos (centres ``ox``, ``oy``, heading ``sin``, ``cos``) in one pass: per element
        the same arithmetic as :meth:`read`'s."""
        found = [self._edge_candidates(float(x), float(y)) for x, y in zip(ox, oy, strict=True)]
        counts = [len(a) for a, _ in found]
        if not sum(counts):
            return [(a, a) for a, _ in found]
        owner = np.repeat(np.arange(len(found)), counts)
        a = np.concatenate([a for a, _ in found])
        b = np.concatenate([b for _, b in found])
        x, y, si, co = ox[owner], oy[owner], sin[owner], cos[owner]
        a_ego = _rotate_many(a[:, 0] - x, a[:, 1] - y, si, co)
        e_ego = _rotate_many(b[:, 0] - x, b[:, 1] - y, si, co) - a_ego
        cuts = np.cumsum(counts)[:-1]
        return list(zip(np.split(a_ego, cuts), np.split(e_ego, cuts), strict=True))

    def _faces_many(self, nb: dict, owner: np.ndarray | None, ox, oy, sin, cos, egos: int):
        """Ego-frame faces of the vehicles of one or many egos (``owner``: each vehicle's
        ego, the egos' centres and heading sin/cos as arrays; None: one ego, as floats)
        that are in range and face their ego: the faces' starts and edge vectors, sorted
        by ego, each face's ego (None for one ego), and which egos are inside a vehicle."""
        if owner is not None:  # each vehicle's own ego's values (the same arithmetic)
            ox, oy, sin, cos = ox[owner], oy[owner], sin[owner], cos[owner]
        angle = np.radians(nb["angle_deg"])
        v_sin, v_cos = np.sin(angle), np.cos(angle)
        half_len = nb["length_m"] * 0.5
        half_wid = nb["width_m"] * 0.5
        front = nb["front_xy_m"]
        # Vehicle centres relative to their ego's centre, world frame.
        rel_x = front[:, 0] - v_sin * half_len - ox
        rel_y = front[:, 1] - v_cos * half_len - oy
        # The ego's centre in each vehicle's own axes (along its heading, to its right).
        along = -(rel_x * v_sin + rel_y * v_cos)
        across = -(rel_x * v_cos - rel_y * v_sin)
        hit = (np.abs(along) <= half_len) & (np.abs(across) <= half_wid)
        inside = (np.array([hit.any()]) if owner is None
                  else np.bincount(owner[hit], minlength=egos) > 0)
        n = len(angle)
        # Face k (front, right, rear, left) is seen when the ego is beyond its line.
        seen = np.empty((n, 4), dtype=bool)
        seen[:, 0] = along > half_len
        seen[:, 1] = across > half_wid
        seen[:, 2] = along < -half_len
        seen[:, 3] = across < -half_wid
        seen &= (np.hypot(rel_x, rel_y) <= self.range_m + half_len + half_wid)[:, None]
        # Centres and vehicle axes in the ego frame (x right, y ahead).
        centre = np.empty((n, 1, 2))
        centre[:, 0, 0] = rel_x * cos - rel_y * sin
        centre[:, 0, 1] = rel_x * sin + rel_y * cos
        rel_sin = v_sin * cos - v_cos * sin  # sin(vehicle angle - ego angle)
        rel_cos = v_cos * cos + v_sin * sin
        axes = np.empty((n, 2, 2))  # [:, 0] = ahead · half length, [:, 1] = right · half width
        axes[:, 0, 0], axes[:, 0, 1] = rel_sin * half_len, rel_cos * half_len
        axes[:, 1, 0], axes[:, 1, 1] = rel_cos * half_wid, -rel_sin * half_wid
        # Corners front-left, front-right, rear-right, rear-left; face k runs k → k+1.
        corners = centre + (_AHEAD_SIGNS * axes[:, None, 0, :]
                            + _RIGHT_SIGNS * axes[:, None, 1, :])
        starts = corners[seen]
        ends = corners[:, _NEXT_CORNER][seen]
        seg_owner = None if owner is None else np.broadcast_to(owner[:, None], seen.shape)[seen]
        return starts, ends - starts, seg_owner, inside

    def _cast(self, a: np.ndarray, e: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
        """Nearest hit per ray on segments a + t·e (t in [0, 1]) in the ego frame."""
        n = len(a)
        a, e = a.astype(np.float32), e.astype(np.float32)
        # Ray λ·d meets segment a + t·e where λ = (a × e)/(d × e), t = (a × d)/(d × e).
        # Both numerators over d are linear in d, so one matmul gives them all.
        # Layout segments × rays: the per-ray minimum then runs down contiguous rows,
        # which numpy does far faster than many short per-row reductions.
        basis = np.empty((2 * n, 2), dtype=np.float32)
        basis[:n, 0], basis[:n, 1] = e[:, 1], -e[:, 0]  # (e_y, -e_x) · d = d × e
        basis[n:, 0], basis[n:, 1] = -a[:, 1], a[:, 0]  # (-a_y, a_x) · d = a × d
        both = basis @ self._ray_dirs_t
        denom, t = both[:n], both[n:]
        lam_num = (a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0])[:, None]  # a × e per segment
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.reciprocal(denom, out=denom)  # parallel ray and segment: ±inf, a miss
            t *= inv
            lam = np.multiply(inv, lam_num, out=inv)
            hit = np.abs(t - np.float32(0.5)) <= np.float32(0.5)
            hit &= lam >= 0
        np.putmask(lam, ~hit, np.float32(self.range_m))
        # groups: where each ego's segments start (many egos at once): a row per ego
        dist = lam.min(axis=0) if groups is None else np.minimum.reduceat(lam, groups, axis=0)
        return np.minimum(dist * np.float32(1.0 / self.range_m), np.float32(1.0))

    def _vehicle_faces(self, nb: Neighbours, ox: float, oy: float, sin: float,
                       cos: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Ego-frame faces of vehicles in range that face the ego; None if it is inside one."""
        starts, edges, _, inside = self._faces_many(_neighbour_arrays(nb), None, ox, oy,
                                                    sin, cos, 1)
        return None if inside[0] else (starts, edges)

    def _edge_candidates(self, ox: float, oy: float) -> tuple[np.ndarray, np.ndarray]:
        """Road-edge segments that can be within range of any point of the ego's grid cell."""
        key = (math.floor(ox / self._cell_m), math.floor(oy / self._cell_m))
        found = self._cells.get(key)
        if found is not None:
            self._cells.move_to_end(key)
            return found
        cx, cy = (key[0] + 0.5) * self._cell_m, (key[1] + 0.5) * self._cell_m
        reach = self.range_m + self._cell_m * math.sqrt(0.5)
        keep = _point_segment_distance(cx, cy, self._edge_a, self._edge_b) <= reach
        found = (self._edge_a[keep], self._edge_b[keep])
        self._cells[key] = found
        if len(self._cells) > _MAX_CACHED_CELLS:
            self._cells.popitem(last=False)
        return found


def _neighbour_arrays(nb: Neighbours) -> dict[str, np.ndarray]:
    """The arrays :meth:`RaySensor._faces_many` needs, of one ego's neighbours."""
    return {"angle_deg": np.asarray(nb.angle_deg, dtype=float),
            "length_m": np.asarray(nb.length_m, dtype=float),
            "width_m": np.asarray(nb.width_m, dtype=float),
            "front_xy_m": np.asarray(nb.front_xy_m, dtype=float).reshape(-1, 2)}


def _concat_neighbours(groups: list[Neighbours]) -> dict[str, np.ndarray]:
    """:func:`_neighbour_arrays` of several egos' neighbours, one after the other."""
    parts = [_neighbour_arrays(g) for g in groups]
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}


def _rotate(xy: np.ndarray, sin: float, cos: float) -> np.ndarray:
    """World vectors → ego frame (x right, y ahead) for an ego heading with this sin/cos."""
    return np.stack([xy[:, 0] * cos - xy[:, 1] * sin, xy[:, 0] * sin + xy[:, 1] * cos], axis=1)


def _rotate_many(dx: np.ndarray, dy: np.ndarray, sin: np.ndarray, cos: np.ndarray) -> np.ndarray:
    """:func:`_rotate` with a sin and cos per vector (the same arithmetic per element)."""
    return np.stack([dx * cos - dy * sin, dx * sin + dy * cos], axis=1)


def _to_ego(points: np.ndarray, ox: float, oy: float, sin: float, cos: float) -> np.ndarray:
    return _rotate(points - np.array([ox, oy]), sin, cos)


def _solid_segments(network: RoadNetwork) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (world) of every segment of the network's solid boundaries."""
    starts, ends = [], []
    for boundary in network.boundaries:
        if boundary.dashed or len(boundary.points) < 2:
            continue
        starts.append(boundary.points[:-1])
        ends.append(boundary.points[1:])
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(starts).astype(float), np.concatenate(ends).astype(float)


def _point_segment_distance(px: float, py: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    e = b - a
    length_sq = np.maximum(np.einsum("ij,ij->i", e, e), 1e-12)
    t = np.clip(((px - a[:, 0]) * e[:, 0] + (py - a[:, 1]) * e[:, 1]) / length_sq, 0.0, 1.0)
    return np.hypot(a[:, 0] + t * e[:, 0] - px, a[:, 1] + t * e[:, 1] - py)
