"""Episode KPIs, computed from the snapshots the simulation hands back.

The :class:`KpiTracker` is fed one :class:`~lanesim.sim.sumo.Snapshot` per decision
and turns them into the KPI row of DESIGN.md §5:

- ``avg_speed_mps``: distance driven ÷ time driven (the time-weighted mean speed,
  from SUMO's odometer, so it is exact between decisions too).
- ``overtakes`` / ``overtaken_by``: every vehicle on the ego's route has a state
  *ahead* (its rear ahead of the ego's front) or *behind* (its front behind the
  ego's rear), measured as distance along the route; side by side keeps the last
  state, so jitter is never counted. Ahead → behind is an overtake, behind →
  ahead an overtaken. Vehicles off the ego's route (an on-ramp) have no state
  until they join it.
- ``lane_changes``: the ego moved to a lane that is neither its lane nor a lane
  its lane connects to; an index change because lanes merge or end (4 → 3 at a
  lane drop, the end of an acceleration lane) follows a connection and is not
  counted.
- ``collisions``: distinct collisions SUMO reports with the ego involved.
- ``min_ttc_s``: smallest gap ÷ closing speed to the leader (NaN if the ego never
  closed in on a leader).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import Snapshot

AHEAD, BEHIND = 1, -1


@dataclass
class KpiTracker:
    network: RoadNetwork
    route: tuple[str, ...]
    offsets_m: dict[str, float] = field(init=False)
    start_time_s: float = field(init=False, default=math.nan)
    start_odometer_m: float = field(init=False, default=0.0)
    end_time_s: float = field(init=False, default=math.nan)
    end_odometer_m: float = field(init=False, default=0.0)
    overtakes: int = field(init=False, default=0)
    overtaken_by: int = field(init=False, default=0)
    lane_changes: int = field(init=False, default=0)
    collision_events: set = field(init=False, default_factory=set)
    min_ttc_s: float = field(init=False, default=math.inf)
    _side: dict[str, int] = field(init=False, default_factory=dict)
    _last_lane: str | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.offsets_m = self.network.route_offsets_m(self.route)

    def route_pos_m(self, road_id: str, lane_pos_m: float) -> float | None:
        offset = self.offsets_m.get(road_id)
        return None if offset is None else offset + lane_pos_m

    def start(self, snap: Snapshot) -> None:
        """The ego has just entered: this is time and distance zero."""
        assert snap.ego is not None
        self.start_time_s = self.end_time_s = snap.time_s
        self.start_odometer_m = self.end_odometer_m = snap.ego.odometer_m
        self._last_lane = snap.ego.lane_id if not snap.ego.road_id.startswith(":") else None
        self._update_sides(snap)

    def update(self, snap: Snapshot) -> None:
        for c in snap.collisions:
            self.collision_events.add(c.other_id)
        ego = snap.ego
        if ego is None:  # arrived or removed: the last known state stands
            self.end_time_s = snap.time_s
            return
        self.end_time_s = snap.time_s
        self.end_odometer_m = ego.odometer_m
        self._update_lane(ego.lane_id, ego.road_id)
        self._update_sides(snap)
        self._update_ttc(snap)

    def _update_lane(self, lane_id: str, road_id: str) -> None:
        if road_id.startswith(":"):
            return  # inside a junction: judged when the ego is back on a normal lane
        last = self._last_lane
        if last is not None and lane_id != last:
            if lane_id not in self.network.lane_successors.get(last, ()):
                self.lane_changes += 1
        self._last_lane = lane_id

    def _update_sides(self, snap: Snapshot) -> None:
        ego = snap.ego
        ego_pos = self.route_pos_m(ego.road_id, ego.lane_pos_m)
        if ego_pos is None:
            return
        nb = snap.neighbours
        # Python floats, not numpy scalars, in the loop: the same values, faster.
        lane_pos, lengths = nb.lane_pos_m.tolist(), nb.length_m.tolist()
        for i, vid in enumerate(nb.ids):
            pos = self.route_pos_m(nb.road_ids[i], lane_pos[i])
            if pos is None:
                continue
            gap = pos - ego_pos
            if gap - lengths[i] > 0:
                side = AHEAD
            elif gap + ego.length_m < 0:
                side = BEHIND
            else:
                continue  # alongside: keep the last state
            before = self._side.get(vid)
            if before == AHEAD and side == BEHIND:
                self.overtakes += 1
            elif before == BEHIND and side == AHEAD:
                self.overtaken_by += 1
            self._side[vid] = side

    def _update_ttc(self, snap: Snapshot) -> None:
        ego = snap.ego
        if ego.leader_id is None:
            return
        nb = snap.neighbours
        try:
            i = nb.ids.index(ego.leader_id)
        except ValueError:
            return
        closing = ego.speed_mps - float(nb.speed_mps[i])
        if closing > 1e-6:
            self.min_ttc_s = min(self.min_ttc_s, max(ego.leader_gap_m, 0.0) / closing)

    @property
    def distance_m(self) -> float:
        return self.end_odometer_m - self.start_odometer_m

    @property
    def elapsed_s(self) -> float:
        return self.end_time_s - self.start_time_s

    def row(self) -> dict[str, float | int]:
        elapsed = self.elapsed_s
        speed = self.distance_m / elapsed if elapsed > 0 else 0.0
        return {
            "avg_speed_mps": speed,
            "avg_speed_kmh": speed * 3.6,
            "distance_m": self.distance_m,
            "overtakes": self.overtakes,
            "overtaken_by": self.overtaken_by,
            "lane_changes": self.lane_changes,
            "lane_changes_per_km": self.lane_changes / max(self.distance_m / 1000, 1e-9)
            if self.distance_m > 0 else 0.0,
            "collisions": len(self.collision_events),
            "min_ttc_s": self.min_ttc_s if math.isfinite(self.min_ttc_s) else math.nan,
        }
