"""Reading, removing and inserting background vehicles: what the traffic window asks of SUMO.

:class:`BackgroundVehicles` works on a running :class:`~lanesim.sim.sumo.Simulation`
with an ego. :meth:`states` reads each vehicle's edge, lane position, lane index
and speed when the window asks (at its upkeep, every few simulated seconds). On
libsumo it uses plain getters: SUMO fills every subscription at every step, and
with 0.5 s steps that cost more (~100 µs a step for ~40 vehicles) than the getters.
Over TraCI, where every getter is a round trip to the SUMO process, each
vehicle gets one variable subscription instead when first seen, so
:meth:`states` reads them all in one message. The details needed to take a
vehicle out and put it back later (type, speed factor, route and the place on
it) are read only when it is taken out, a few times a second at most.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from lanesim.sim.sumo.simulation import Simulation

_SPEED, _ROAD_ID, _LANE_INDEX, _LANE_POSITION = 0x40, 0x50, 0x52, 0x56
_VARS = [_ROAD_ID, _LANE_POSITION, _LANE_INDEX, _SPEED]

_REMOVE_VAPORIZED = 3


class VehicleState(NamedTuple):
    """One background vehicle after the last step (a tuple: made by the hundred)."""

    road_id: str
    lane_pos_m: float
    lane_index: int
    speed_mps: float


@dataclass(frozen=True)
class VehicleDetails:
    type_id: str
    speed_factor: float
    route: tuple[str, ...]
    route_index: int


class BackgroundVehicles:
    """The background vehicles of one episode (the egos are never touched).

    ``ego_ids``: the ego's id, or the ids of several egos in one SUMO.
    """

    def __init__(self, sim: Simulation, ego_ids: str | tuple[str, ...]) -> None:
        self._sim = sim
        self._api = sim.api
        self._egos = {ego_ids} if isinstance(ego_ids, str) else set(ego_ids)
        self._subscribe = sim.backend == "traci"
        self._subscribed: set[str] = set()
        self._routes: dict[tuple[str, ...], str] = {}
        self._type_max_mps: dict[str, float] = {}

    def ids(self) -> tuple[str, ...]:
        """Background vehicles on the road now (not those still waiting to enter)."""
        egos = self._egos
        return tuple(v for v in self._api.vehicle.getIDList() if v not in egos)

    def add_ego(self, ego_id: str) -> None:
        """Count ``ego_id`` among the egos from now on."""
        self._egos.add(ego_id)

    def remove_ego(self, ego_id: str) -> None:
        """``ego_id`` is no ego any more (it left the road)."""
        self._egos.discard(ego_id)

    def waiting(self) -> set[str]:
        """Vehicles SUMO was asked to insert that have not entered yet."""
        return set(self._api.simulation.getPendingVehicles())

    def states(self, ids: tuple[str, ...]) -> dict[str, VehicleState]:
        """Edge, lane position, lane index and speed of each of ``ids`` (after the last step)."""
        vehicle = self._api.vehicle
        road, pos, lane, speed = (vehicle.getRoadID, vehicle.getLanePosition,
                                  vehicle.getLaneIndex, vehicle.getSpeed)
        if not self._subscribe:  # libsumo: plain getters
            return {vid: VehicleState(road(vid), pos(vid), lane(vid), speed(vid)) for vid in ids}
        results = self._subscription_results(ids)
        out = {}
        for vid in ids:
            r = results.get(vid)
            if r and _ROAD_ID in r:
                out[vid] = VehicleState(r[_ROAD_ID], r[_LANE_POSITION], r[_LANE_INDEX],
                                        r[_SPEED])
            else:  # subscribed just now: its values come with the next step
                out[vid] = VehicleState(road(vid), pos(vid), lane(vid), speed(vid))
        return out

    def _subscription_results(self, ids: tuple[str, ...]) -> dict:
        for vid in ids:
            if vid not in self._subscribed:
                self._api.vehicle.subscribe(vid, _VARS)
                self._subscribed.add(vid)
        return self._api.vehicle.getAllSubscriptionResults()

    def details(self, vid: str) -> VehicleDetails:
        vehicle = self._api.vehicle
        return VehicleDetails(vehicle.getTypeID(vid), vehicle.getSpeedFactor(vid),
                              tuple(vehicle.getRoute(vid)), vehicle.getRouteIndex(vid))

    def type_max_speed(self, type_id: str) -> float:
        """A vehicle type's top speed."""
        top = self._type_max_mps.get(type_id)
        if top is None:
            top = self._type_max_mps[type_id] = self._api.vehicletype.getMaxSpeed(type_id)
        return top

    def remove(self, vid: str) -> None:
        """Take a vehicle out, on the road or still waiting to enter."""
        if vid in self._subscribed:  # SUMO would look for it at the next step otherwise
            self._api.vehicle.unsubscribe(vid)
            self._subscribed.discard(vid)
        self._sim._guard(lambda: self._api.vehicle.remove(vid, _REMOVE_VAPORIZED),
                         f"removing vehicle {vid}")

    def insert(self, vid: str, edges: tuple[str, ...], type_id: str, lane_index: int,
               pos_m: float, speed_mps: float, speed_factor: float) -> None:
        """Ask SUMO to put a vehicle at ``pos_m`` on the first of ``edges`` at the next step.

        SUMO inserts it only where it fits safely at that speed; one that does
        not fit stays waiting (not in :meth:`ids`) until it is removed. The
        speed is capped by what the vehicle may drive there (SUMO drops a
        vehicle asked to enter faster than that).
        """
        api = self._api
        route_id = self._routes.get(edges)
        if route_id is None:
            route_id = f"window_route{len(self._routes)}"
            self._sim._guard(lambda: api.route.add(route_id, list(edges)), "adding a route")
            self._routes[edges] = route_id
        top = self.type_max_speed(type_id)
        limit = api.lane.getMaxSpeed(f"{edges[0]}_{lane_index}") * speed_factor
        speed = max(0.0, min(speed_mps, top, limit) - 0.01)
        self._sim._guard(lambda: api.vehicle.add(
            vid, route_id, typeID=type_id, depart="now", departLane=str(lane_index),
            departPos=f"{pos_m:.2f}", departSpeed=f"{speed:.2f}"), f"inserting vehicle {vid}")
        api.vehicle.setSpeedFactor(vid, speed_factor)

    def hold_speed(self, vid: str, speed_mps: float | None) -> None:
        """Keep a vehicle at ``speed_mps`` (braking still allowed); None hands it back."""
        self._api.vehicle.setSpeed(vid, -1.0 if speed_mps is None else float(speed_mps))
