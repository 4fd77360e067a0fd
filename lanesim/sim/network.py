"""Static road geometry of a SUMO network, read once with ``sumolib``.

A :class:`RoadNetwork` knows the network's edges and lanes (shapes, widths,
speed limits), the lane boundaries a renderer draws and lane detection is
scored against, and the drivable routes: every source→sink path of edges a
passenger car may use, longest first. Nothing here runs SUMO; the file is first
read by a parser that refuses DTDs and entities
(:mod:`lanesim.sim.sumo.untrusted_xml`), and problems become
:class:`~lanesim.core.errors.LanesimError` with the line and column of the fault.
A network whose edges or routes are absurdly long (:data:`MAX_ROAD_LENGTH_M`) is
refused, since the work lanesim does per road grows with its length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import sumolib

from lanesim.core.errors import LanesimError
from lanesim.sim.sumo.untrusted_xml import check_once

#: A route shorter than this is of no use for an episode.
MIN_USEFUL_ROUTE_M = 500.0
#: Route enumeration stops after this many paths (large city networks).
MAX_ROUTES = 2000
#: No edge and no route may be longer: 200 km is two hours at motorway speed, far
#: beyond any episode, while the work done per road (its drawing, its routes, the
#: traffic along them) grows with its length (a 2,000 km road took minutes to set up
#: a 10 s episode).
MAX_ROAD_LENGTH_M = 200_000.0


@dataclass(frozen=True)
class Lane:
    id: str
    edge_id: str
    index: int
    width_m: float
    speed_mps: float
    length_m: float
    shape: np.ndarray = field(repr=False)  # (n, 2) centre line, metres
    internal: bool = False


@dataclass(frozen=True)
class Edge:
    id: str
    from_node: str
    to_node: str
    lanes: tuple[Lane, ...]
    length_m: float
    speed_mps: float
    outgoing: tuple[str, ...]

    @property
    def lane_count(self) -> int:
        return len(self.lanes)


@dataclass(frozen=True)
class Boundary:
    """One lane boundary line: solid at a road's edge, dashed between lanes."""

    points: np.ndarray = field(repr=False)  # (n, 2) world metres
    dashed: bool
    edge_id: str


def offset_polyline(shape: np.ndarray, offset_m: float) -> np.ndarray:
    """Shift a polyline sideways by ``offset_m`` (positive = left of travel)."""
    shape = np.asarray(shape, dtype=float)
    if len(shape) < 2:
        return shape.copy()
    seg = np.diff(shape, axis=0)
    seg_len = np.linalg.norm(seg, axis=1, keepdims=True)
    seg_dir = seg / np.maximum(seg_len, 1e-9)
    # Normal at each vertex: average of adjacent segment normals (mitre joint).
    normals = np.stack([-seg_dir[:, 1], seg_dir[:, 0]], axis=1)
    vertex_normals = np.empty_like(shape)
    vertex_normals[0] = normals[0]
    vertex_normals[-1] = normals[-1]
    if len(shape) > 2:
        mid = normals[:-1] + normals[1:]
        mid /= np.maximum(np.linalg.norm(mid, axis=1, keepdims=True), 1e-9)
        cos_half = np.sum(mid * normals[1:], axis=1, keepdims=True)
        vertex_normals[1:-1] = mid / np.maximum(cos_half, 0.3)
    return shape + vertex_normals * offset_m


def check_xml(path: Path) -> None:
    """Raise a LanesimError naming line and column if ``path`` is not well-formed XML,
    or if it declares a DTD or entities (refused before SUMO or sumolib reads it)."""
    check_once(path)


def _polyline_length_m(shape: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(shape, axis=0), axis=1).sum()) if len(shape) > 1 else 0.0


def _too_long(where: Path, what: str, length_m: float) -> LanesimError:
    shown = f"{length_m / 1000:,.0f} km" if math.isfinite(length_m) else f"{length_m} m"
    return LanesimError(where, f"{what} is {shown} long; lanesim takes roads of at most "
                        f"{MAX_ROAD_LENGTH_M / 1000:.0f} km, two hours at motorway speed and "
                        "far beyond any episode", "cut the network to the part the ego drives")


class RoadNetwork:
    """A SUMO ``.net.xml`` as geometry plus the routes that can be driven on it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path).resolve()
        check_xml(self.path)
        try:
            net = sumolib.net.readNet(str(self.path), withInternal=True)
        except Exception as err:  # sumolib raises bare exceptions on bad content
            raise LanesimError(self.path, f"not a SUMO network: {err}",
                               "build it with 'lanesim net build' or netconvert") from None
        self._net = net
        self.edges: dict[str, Edge] = {}
        self.internal_lanes: list[Lane] = []
        for sumo_edge in net.getEdges(withInternal=True):
            internal = sumo_edge.getFunction() == "internal"
            lanes = tuple(
                Lane(
                    id=lane.getID(),
                    edge_id=sumo_edge.getID(),
                    index=lane.getIndex(),
                    width_m=float(lane.getWidth()),
                    speed_mps=float(lane.getSpeed()),
                    length_m=float(lane.getLength()),
                    shape=np.asarray(lane.getShape(), dtype=float)[:, :2],
                    internal=internal,
                )
                for lane in sumo_edge.getLanes()
            )
            for lane in lanes:
                length_m = max(lane.length_m, _polyline_length_m(lane.shape))
                if not length_m <= MAX_ROAD_LENGTH_M:  # NaN too
                    raise _too_long(self.path, f"lane '{lane.id}'", length_m)
            if internal:
                self.internal_lanes.extend(lanes)
                continue
            if sumo_edge.getFunction() not in ("", "normal") or not sumo_edge.allows("passenger"):
                continue
            self.edges[sumo_edge.getID()] = Edge(
                id=sumo_edge.getID(),
                from_node=sumo_edge.getFromNode().getID(),
                to_node=sumo_edge.getToNode().getID(),
                lanes=lanes,
                length_m=float(sumo_edge.getLength()),
                speed_mps=float(sumo_edge.getSpeed()),
                outgoing=tuple(
                    e.getID() for e in sumo_edge.getOutgoing() if e.allows("passenger")
                ),
            )
        if not self.edges:
            raise LanesimError(self.path, "the network has no edge a car may drive on",
                               "check the edges' allow/disallow attributes")
        # From the lane shapes themselves: sumolib's boundary is the node box, which
        # on a straight road has no height at all.
        points = np.concatenate([lane.shape for e in self.edges.values() for lane in e.lanes])
        margin = max(lane.width_m for e in self.edges.values() for lane in e.lanes)
        (xmin, ymin), (xmax, ymax) = points.min(axis=0) - margin, points.max(axis=0) + margin
        self.bounds = (float(xmin), float(ymin), float(xmax), float(ymax))
        # Enumerated now (nearly every use needs them), so that a route too long is
        # refused when the network loads, before anything is drawn or simulated on it.
        _ = self.routes

    @property
    def name(self) -> str:
        return self.path.name.removesuffix(".net.xml")

    def lane(self, lane_id: str) -> Lane:
        edge_id, _, index = lane_id.rpartition("_")
        if edge_id in self.edges:
            return self.edges[edge_id].lanes[int(index)]
        for lane in self.internal_lanes:
            if lane.id == lane_id:
                return lane
        raise KeyError(lane_id)

    @cached_property
    def routes(self) -> list[tuple[str, ...]]:
        """Every source→sink path of edges, longest first (ties by edge ids)."""
        incoming: dict[str, int] = {e: 0 for e in self.edges}
        for edge in self.edges.values():
            for out in edge.outgoing:
                if out in incoming:
                    incoming[out] += 1
        sources = sorted(e for e, n in incoming.items() if n == 0)
        if not sources:  # a ring road: start anywhere
            sources = sorted(self.edges)[:1]
        found: list[tuple[str, ...]] = []

        def walk(path: list[str]) -> None:
            if len(found) >= MAX_ROUTES:
                return
            nxt = [e for e in self.edges[path[-1]].outgoing if e in self.edges and e not in path]
            if not nxt:
                found.append(tuple(path))
                return
            for edge_id in sorted(nxt):
                path.append(edge_id)
                walk(path)
                path.pop()

        for source in sources:
            walk([source])
        found.sort(key=lambda r: (-self.route_length_m(r), r))
        if found and not self.route_length_m(found[0]) <= MAX_ROAD_LENGTH_M:
            route = found[0]
            raise _too_long(self.path, f"the route from edge '{route[0]}' to '{route[-1]}' "
                            f"({len(route)} edges)", self.route_length_m(route))
        return found

    def route_length_m(self, route: tuple[str, ...]) -> float:
        return sum(self.edges[e].length_m for e in route)

    def longest_route(self) -> tuple[str, ...]:
        route = self.routes[0]
        if self.route_length_m(route) < MIN_USEFUL_ROUTE_M:
            raise LanesimError(
                self.path,
                f"longest drivable route is {self.route_length_m(route):.0f} m",
                f"a scenario needs at least {MIN_USEFUL_ROUTE_M:.0f} m of road",
            )
        return route

    def route_offsets_m(self, route: tuple[str, ...]) -> dict[str, float]:
        """Distance from the route's start to the start of each of its edges."""
        offsets, total = {}, 0.0
        for edge_id in route:
            offsets[edge_id] = total
            total += self.edges[edge_id].length_m
        return offsets

    def max_lanes(self, route: tuple[str, ...]) -> int:
        return max(self.edges[e].lane_count for e in route)

    @cached_property
    def boundaries(self) -> list[Boundary]:
        """Lane boundary lines of every normal edge: outer solid, inner dashed."""
        lines: list[Boundary] = []
        for edge in self.edges.values():
            for lane in edge.lanes:
                right = offset_polyline(lane.shape, -lane.width_m / 2)
                lines.append(Boundary(right, dashed=lane.index > 0, edge_id=edge.id))
            top = edge.lanes[-1]
            lines.append(Boundary(offset_polyline(top.shape, top.width_m / 2), False, edge.id))
        return lines

    def summary(self) -> dict:
        """Facts a user wants first: edges, lanes, length, speed limits, routes."""
        routes = self.routes
        return {
            "file": str(self.path),
            "edges": len(self.edges),
            "lanes_per_edge": {e.id: e.lane_count for e in self.edges.values()},
            "total_edge_length_m": round(sum(e.length_m for e in self.edges.values()), 1),
            "speed_limits_mps": sorted({round(e.speed_mps, 2) for e in self.edges.values()}),
            "routes": [
                {"edges": list(r), "length_m": round(self.route_length_m(r), 1),
                 "max_lanes": self.max_lanes(r)}
                for r in routes[:10]
            ],
            "route_count": len(routes),
        }

    def check_usable(self) -> tuple[str, ...]:
        """The longest route, or a LanesimError if no route is useful for an episode."""
        route = self.longest_route()
        if self.max_lanes(route) < 2:
            multi = [r for r in self.routes if self.max_lanes(r) >= 2
                     and self.route_length_m(r) >= MIN_USEFUL_ROUTE_M]
            if not multi:
                raise LanesimError(self.path, "no drivable route has two or more lanes",
                                   "lane changes need at least 2 lanes somewhere")
            route = multi[0]
        return route

    @cached_property
    def lane_successors(self) -> dict[str, frozenset[str]]:
        """Normal lane id → the normal lanes it connects to (through junctions)."""
        successors: dict[str, frozenset[str]] = {}
        for edge in self._net.getEdges(withInternal=False):
            for lane in edge.getLanes():
                successors[lane.getID()] = frozenset(
                    c.getToLane().getID() for c in lane.getOutgoing())
        return successors
