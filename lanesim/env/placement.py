"""Finding room for an ego in moving traffic: where on a lane it fits, and how fast.

:class:`FreePlaces` looks along a route for the place nearest a wanted position where an
ego fits between a follower and a leader (:func:`gap_fits`), and the speed to put it
there at. Places handed out in the current step (:attr:`FreePlaces.claims`) count as
vehicles: SUMO's lane lists show a newly inserted vehicle only after the next step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lanesim.sim.network import RoadNetwork
from lanesim.sim.route import RouteCoordinates
from lanesim.sim.sumo import Simulation

#: Longest vehicle assumed between two fronts (a truck), the ego's own length, the
#: standstill gap kept to each, and the time gaps a placed ego keeps to its leader and
#: leaves its follower; a follower faster than the ego also needs time to brake.
LONGEST_M, EGO_LENGTH_M, STANDSTILL_M = 12.0, 5.0, 5.0
HEADWAY_S, CLOSING_S = 0.5, 2.0
#: No ego is placed closer than this to either end of an edge.
PLACE_MARGIN_M = 10.0
#: A respawned ego starts at this share of its lane's speed limit (at most its top speed).
RESPAWN_SPEED_SHARE = 0.8



@dataclass
class Place:
    """Where an ego is put: a lane of a route edge, a position along it, a speed."""

    edge_id: str
    lane_index: int
    pos_m: float
    speed_mps: float

    @property
    def lane_id(self) -> str:
        return f"{self.edge_id}_{self.lane_index}"


class FreePlaces:
    """Free places on ``route`` of ``network`` in ``sim``'s traffic, for an ego whose
    top speed is ``max_speed_mps``."""

    def __init__(self, sim: Simulation, network: RoadNetwork, route: tuple[str, ...],
                 coords: RouteCoordinates, max_speed_mps: float) -> None:
        self.sim, self.network, self.route, self.coords = sim, network, route, coords
        self.max_speed_mps = max_speed_mps
        #: Places given this step, by ego.
        self.claims: dict[str, Place] = {}

    def near(self, s: float, lane_index: int, skip: str,
                         search_m: float = 400.0) -> Place | None:
        """The free place on ``lane_index`` nearest to route position ``s`` (within
        ``search_m``), and the speed to start at there (see :func:`gap_fits`); other egos
        and places given this step count as vehicles. None if there is none."""
        cap = min(self.max_speed_mps, RESPAWN_SPEED_SHARE *
                  max(self.network.edges[e].speed_mps for e in self.route))
        best: tuple[float, Place] | None = None
        for k, edge_id in enumerate(self.route):
            start = self.coords.start_m[edge_id]
            edge = self.network.edges[edge_id]
            if start > s + search_m or start + edge.length_m < s - search_m:
                continue
            lane = min(lane_index, edge.lane_count - 1)
            others = [(-np.inf, 0.0), *self._vehicles_around(k, lane, skip), (np.inf, 0.0)]
            target = s - start
            for (behind, v_behind), (ahead, v_ahead) in zip(others[:-1], others[1:],
                                                             strict=True):
                speed = min(cap, v_ahead) if np.isfinite(ahead) else cap
                low, high = gap_fits(behind, v_behind, ahead, speed)
                low, high = max(low, PLACE_MARGIN_M), min(high, edge.length_m - PLACE_MARGIN_M)
                if low > high:
                    continue
                pos = min(max(target, low), high)
                miss = abs(start + pos - s)
                if miss <= search_m and (best is None or miss < best[0]):
                    best = (miss, Place(edge_id, lane, float(pos), float(speed)))
        return None if best is None else best[1]

    def _vehicles_around(self, k: int, lane: int, skip: str) -> list[tuple[float, float]]:
        """(front position, speed) of the vehicles on lane ``lane`` of route edge ``k`` and
        of its neighbours on the route, in edge ``k``'s coordinates, front to back sorted."""
        found = []
        here = self.network.edges[self.route[k]]
        for j in (k - 1, k, k + 1):
            if not 0 <= j < len(self.route):
                continue
            edge = self.network.edges[self.route[j]]
            offset = -edge.length_m if j < k else here.length_m if j > k else 0.0
            lane_id = f"{edge.id}_{min(lane, edge.lane_count - 1)}"
            found += [(p + offset, v) for vid, p, v in self.sim.lane_vehicles(lane_id)
                      if vid != skip and vid not in self.claims]
            found += [(c.pos_m + offset, c.speed_mps) for other, c in self.claims.items()
                      if other != skip and c.lane_id == lane_id]
        return sorted(found)


def gap_fits(behind_m: float, behind_speed_mps: float, ahead_m: float,
             speed_mps: float) -> tuple[float, float]:
    """Where between a follower's front (``behind_m``) and a leader's front (``ahead_m``)
    an ego going ``speed_mps`` (no faster than its leader) can be put: the interval
    of front positions that keeps :data:`HEADWAY_S` plus the standstill gap to the
    leader's rear, and leaves the follower the same plus :data:`CLOSING_S` per m/s it is
    faster. Empty when low > high."""
    low = (behind_m + EGO_LENGTH_M + STANDSTILL_M + HEADWAY_S * behind_speed_mps
           + CLOSING_S * max(0.0, behind_speed_mps - speed_mps))
    high = ahead_m - LONGEST_M - STANDSTILL_M - HEADWAY_S * speed_mps
    return low, high
