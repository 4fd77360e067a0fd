"""Route coordinates: how far along the ego's route a place on any edge of the network is.

The traffic window, the highway-env observation types and the KPIs measure
"ahead" and "behind" along the route with these, on ramps and merges too.
"""

from __future__ import annotations

import heapq

from lanesim.sim.network import RoadNetwork


class RouteCoordinates:
    """Distance along the ego's route for a place on any edge of the network.

    Edges of the route have their route offset. An edge that leads onto the
    route (an on-ramp) is placed so that its traffic reaches the route where
    it joins it; an edge that leaves the route (an off-ramp) continues from
    where it leaves. Edges that neither reach nor leave the route (the other
    carriageway) have no position.
    """

    def __init__(self, network: RoadNetwork, route: tuple[str, ...]) -> None:
        self.route_edges = frozenset(route)
        self.start_m: dict[str, float] = dict(network.route_offsets_m(route))
        edges = network.edges
        # Upstream: the shortest way from each edge's start onto the route.
        predecessors: dict[str, list[str]] = {e: [] for e in edges}
        for edge in edges.values():
            for out in edge.outgoing:
                if out in predecessors:
                    predecessors[out].append(edge.id)
        to_route = {e: (0.0, self.start_m[e]) for e in route}
        queue = [(0.0, e) for e in route]
        while queue:
            dist, e = heapq.heappop(queue)
            if dist > to_route[e][0]:
                continue
            for p in predecessors[e]:
                if p in self.start_m and p in route:
                    continue
                cand = dist + edges[p].length_m
                if p not in to_route or cand < to_route[p][0]:
                    to_route[p] = (cand, to_route[e][1])
                    heapq.heappush(queue, (cand, p))
        for e, (dist, join_m) in to_route.items():
            self.start_m.setdefault(e, join_m - dist)
        # Downstream: edges reached from the route's edges that are not on it.
        frontier = [(self.start_m[e] + edges[e].length_m, e) for e in route]
        while frontier:
            end_m, e = frontier.pop()
            for out in edges[e].outgoing:
                if out in edges and out not in self.start_m:
                    self.start_m[out] = end_m
                    frontier.append((end_m + edges[out].length_m, out))

    def s(self, road_id: str, lane_pos_m: float) -> float | None:
        start = self.start_m.get(road_id)
        return None if start is None else start + lane_pos_m
