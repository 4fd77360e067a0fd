"""highway-env's observation types — kinematics, occupancy grid, time to collision.

Researchers compare state representations across simulators, so these follow
highway-env's definitions (``highway_env/envs/common/observation.py`` and its
``compute_ttc_grid``) in meaning and normalisation, computed from a SUMO
snapshot. highway-env's roads run along its x axis; here the axes are the
road's own at the ego (:class:`RoadFrame`): x forward along the ego's lane, y
to its right (highway-env's y grows towards the right-hand lanes), headings
relative to the road, positive turning right. Positions are vehicle centres.

==================  ==========================  ===================================
key                 dtype, shape                content
==================  ==========================  ===================================
kinematics          float32 (vehicles_count,    row 0 the ego (absolute: x = distance
                    len(features))              along its route, y = right of the
                                                leftmost lane's centre, vx, vy its
                                                velocity); then the nearest vehicles
                                                within perception_distance_m by |x|,
                                                x, y, vx, vy relative to the ego;
                                                absent rows 0. x ÷ ±perception
                                                distance, y ÷ ±(4 m × lanes), vx, vy ÷
                                                ±80 m/s, each clipped to [−1, 1];
                                                presence, heading, cos_h, sin_h as is
occupancy_grid      float32 (len(grid_features),  per cell of grid_size_m / grid_step_m
                    nx, ny)                     (x rows, y columns): presence, vx, vy
                                                of the vehicle whose centre is in it
                                                (relative to the ego, ÷ ±80 m/s; the
                                                ego's own cell included), on_road 1
                                                where the cell's centre is on a lane
time_to_collision   float32 (3, 3, horizon ÷    [speed, lane, time]: speeds = target
                    decision interval)          speed − step, target, + step (clipped
                                                to [0, max]); lanes = left, ego,
                                                right; a vehicle's predicted
                                                collision time at constant speeds
                                                marks its bin 1 (0.5 at the ends of
                                                its length); a lane that does not
                                                exist is 1 throughout
==================  ==========================  ===================================
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from gymnasium import spaces

from lanesim.core.scenario import ObservationConfig
from lanesim.observe.stacks import DecisionView
from lanesim.sim.network import RoadNetwork
from lanesim.sim.route import RouteCoordinates
from lanesim.sim.sumo import EgoState

#: highway-env's ``Vehicle.MAX_SPEED``: its velocity ranges are ±2× this.
MAX_SPEED_MPS = 40.0
#: highway-env's ``AbstractLane.DEFAULT_WIDTH``: its y range is ± this × lanes.
LANE_WIDTH_M = 4.0


class RoadFrame:
    """The road's direction at the ego and the ego's place along its route."""

    def __init__(self, network: RoadNetwork, route: tuple[str, ...]) -> None:
        self.network = network
        self.coords = RouteCoordinates(network, route)
        self.max_lanes = network.max_lanes(route)

    @lru_cache(maxsize=512)  # noqa: B019  (one frame per env; lanes are few)
    def _lane(self, lane_id: str) -> tuple[np.ndarray, np.ndarray, float] | None:
        try:
            lane = self.network.lane(lane_id)
        except KeyError:
            return None
        shape = lane.shape
        if len(shape) < 2:
            return None
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(shape, axis=0).T))])
        return shape, cum, cum[-1] / max(lane.length_m, 1e-6)

    def heading_deg(self, ego: EgoState) -> float:
        """The ego lane's direction where the ego is (SUMO angle: 0 north, clockwise).

        During a lane change this stays the road's direction, while the ego's own
        angle turns; off the known lanes it is the ego's angle.
        """
        geometry = self._lane(ego.lane_id)
        if geometry is None:
            return ego.angle_deg
        shape, cum, scale = geometry
        i = int(np.clip(np.searchsorted(cum, ego.lane_pos_m * scale) - 1, 0, len(shape) - 2))
        dx, dy = shape[i + 1] - shape[i]
        return math.degrees(math.atan2(dx, dy)) % 360.0

    def along_route_m(self, ego: EgoState) -> float:
        s = self.coords.s(ego.road_id, ego.lane_pos_m)
        return float(ego.odometer_m if s is None else s)


def road_axes(heading_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (world x east, y north) of the road's forward and right directions."""
    r = math.radians(heading_deg)
    return np.array([math.sin(r), math.cos(r)]), np.array([math.cos(r), -math.sin(r)])


def _relative(view: DecisionView, road: RoadFrame):
    """Neighbours in the road frame: (x, y, heading rad, speed) arrays, and the ego's heading."""
    ego, nb = view.ego, view.snapshot.neighbours
    heading = road.heading_deg(ego)
    forward, right = road_axes(heading)
    d = nb.centres_m() - np.asarray(ego.centre_m) if len(nb) else np.zeros((0, 2))
    rel_heading = np.radians(nb.angle_deg - heading)
    ego_heading = math.radians(ego.angle_deg - heading)
    return d @ forward, d @ right, rel_heading, np.asarray(nb.speed_mps, float), ego_heading


def _wrap(angle_rad: np.ndarray) -> np.ndarray:
    return (angle_rad + np.pi) % (2 * np.pi) - np.pi


def _lmap(v, lo: float, hi: float):
    return 2.0 * (v - lo) / (hi - lo) - 1.0


class _NoStack:
    """highway-env's parts keep no frame stack: a reset observes as any decision does."""

    def reset(self, view: DecisionView) -> np.ndarray:
        return self.observe(view)


class KinematicsObservation(_NoStack):
    key = "kinematics"

    def __init__(self, cfg: ObservationConfig, road: RoadFrame) -> None:
        self.road = road
        self.count = cfg.vehicles_count
        self.features = tuple(cfg.features)
        self.see_behind = cfg.see_behind
        self.distance_m = cfg.perception_distance_m
        bounded = {"presence": (0.0, 1.0), "heading": (-np.pi, np.pi),
                   "cos_h": (-1.0, 1.0), "sin_h": (-1.0, 1.0)}
        low, high = zip(*(bounded.get(f, (-1.0, 1.0)) for f in self.features), strict=True)
        self._low = np.tile(np.array(low, np.float32), (self.count, 1))
        self._high = np.tile(np.array(high, np.float32), (self.count, 1))

    def space(self) -> spaces.Space:
        return spaces.Box(self._low, self._high, dtype=np.float32)

    def observe(self, view: DecisionView) -> np.ndarray:
        ego = view.ego
        x, y, h, v, ego_h = _relative(view, self.road)
        ego_vx, ego_vy = ego.speed_mps * math.cos(ego_h), ego.speed_mps * math.sin(ego_h)
        seen = np.hypot(x, y) < self.distance_m
        if not self.see_behind:
            seen &= x > -2.0 * ego.length_m
        order = np.flatnonzero(seen)
        order = order[np.argsort(np.abs(x[order]), kind="stable")][: self.count - 1]
        lanes = max(view.lane_count, 1)
        columns = {
            "presence": np.ones(len(order) + 1),
            "x": np.r_[self.road.along_route_m(ego), x[order]],
            "y": np.r_[(lanes - 1 - ego.lane_index) * view.lane_width_m - ego.lateral_offset_m,
                       y[order]],
            "vx": np.r_[ego_vx, v[order] * np.cos(h[order]) - ego_vx],
            "vy": np.r_[ego_vy, v[order] * np.sin(h[order]) - ego_vy],
            "heading": _wrap(np.r_[ego_h, h[order]]),
        }
        columns["cos_h"], columns["sin_h"] = np.cos(columns["heading"]), np.sin(columns["heading"])
        y_range = LANE_WIDTH_M * self.road.max_lanes
        ranges = {"x": self.distance_m, "y": y_range,
                  "vx": 2 * MAX_SPEED_MPS, "vy": 2 * MAX_SPEED_MPS}
        out = np.zeros((self.count, len(self.features)), np.float32)
        for j, name in enumerate(self.features):
            col = columns[name]
            if name in ranges:
                col = np.clip(_lmap(col, -ranges[name], ranges[name]), -1.0, 1.0)
            out[: len(col), j] = col
        return out


class OccupancyGridObservation(_NoStack):
    key = "occupancy_grid"

    def __init__(self, cfg: ObservationConfig, road: RoadFrame) -> None:
        self.road = road
        self.features = tuple(cfg.grid_features)
        x0, x1, y0, y1 = cfg.grid_size_m
        self.origin = np.array([x0, y0])
        self.step = np.array(cfg.grid_step_m, float)
        self.shape = (int(math.floor((x1 - x0) / self.step[0])),
                      int(math.floor((y1 - y0) / self.step[1])))
        ix, iy = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        self._cells = np.stack([(ix + 0.5) * self.step[0] + x0,
                                (iy + 0.5) * self.step[1] + y0], -1).reshape(-1, 2)
        self._radius_m = float(np.max(np.hypot(*self._cells.T))) + float(self.step.max())
        if "on_road" in self.features:
            self._segments = _lane_segments(road.network)

    def space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (len(self.features), *self.shape), np.float32)

    def observe(self, view: DecisionView) -> np.ndarray:
        ego = view.ego
        x, y, h, v, ego_h = _relative(view, self.road)
        ego_vx, ego_vy = ego.speed_mps * math.cos(ego_h), ego.speed_mps * math.sin(ego_h)
        # The ego is in its own cell (highway-env lists it among the road's vehicles);
        # where two share a cell the nearer one wins, the ego over all.
        far_first = np.argsort(-np.hypot(x, y), kind="stable")
        xs, ys = np.r_[x[far_first], 0.0], np.r_[y[far_first], 0.0]
        values = {"presence": np.ones(len(xs)),
                  "vx": np.r_[v[far_first] * np.cos(h[far_first]) - ego_vx, 0.0],
                  "vy": np.r_[v[far_first] * np.sin(h[far_first]) - ego_vy, 0.0]}
        for k in ("vx", "vy"):
            values[k] = np.clip(_lmap(values[k], -2 * MAX_SPEED_MPS, 2 * MAX_SPEED_MPS), -1, 1)
        ix = np.floor((xs - self.origin[0]) / self.step[0]).astype(int)
        iy = np.floor((ys - self.origin[1]) / self.step[1]).astype(int)
        inside = (ix >= 0) & (ix < self.shape[0]) & (iy >= 0) & (iy < self.shape[1])
        grid = np.zeros((len(self.features), *self.shape), np.float32)
        for layer, name in enumerate(self.features):
            if name == "on_road":
                grid[layer] = self._on_road(ego).reshape(self.shape)
            else:
                grid[layer, ix[inside], iy[inside]] = values[name][inside]
        return grid

    def _on_road(self, ego: EgoState) -> np.ndarray:
        forward, right = road_axes(self.road.heading_deg(ego))
        points = np.asarray(ego.centre_m) + self._cells @ np.stack([forward, right])
        a, b, half_width, mid, half_len = self._segments
        near = np.hypot(*(mid - ego.centre_m).T) < self._radius_m + half_len
        if not near.any():
            return np.zeros(len(points), np.float32)
        a, b, half_width = a[near], b[near], half_width[near]
        ab = b - a
        t = np.clip(((points[:, None, :] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-9),
                    0.0, 1.0)
        dist = np.hypot(*(points[:, None, :] - (a + t[..., None] * ab)).transpose(2, 0, 1))
        return (dist <= half_width).any(axis=1).astype(np.float32)


def _lane_segments(network: RoadNetwork):
    """Every lane's centre-line segments: starts, ends, half widths, midpoints, half lengths."""
    lanes = [lane for e in network.edges.values() for lane in e.lanes] + network.internal_lanes
    a, b, w = [], [], []
    for lane in lanes:
        if len(lane.shape) >= 2:
            a.append(lane.shape[:-1])
            b.append(lane.shape[1:])
            w.append(np.full(len(lane.shape) - 1, lane.width_m / 2))
    a, b, w = np.concatenate(a), np.concatenate(b), np.concatenate(w)
    return a, b, w, (a + b) / 2, np.hypot(*(b - a).T) / 2


class TimeToCollisionObservation(_NoStack):
    key = "time_to_collision"

    def __init__(self, cfg: ObservationConfig, road: RoadFrame, decision_interval_s: float,
                 speed_step_mps: float) -> None:
        self.road = road
        self.dt = decision_interval_s
        self.bins = max(int(cfg.ttc_horizon_s / decision_interval_s), 1)
        self.speed_step_mps = speed_step_mps

    def space(self) -> spaces.Space:
        return spaces.Box(0.0, 1.0, (3, 3, self.bins), np.float32)

    def observe(self, view: DecisionView) -> np.ndarray:
        ego, nb = view.ego, view.snapshot.neighbours
        x, _, h, v, ego_h = _relative(view, self.road)
        speeds = np.clip(view.target_speed_mps + np.array([-1.0, 0.0, 1.0]) * self.speed_step_mps,
                         0.0, view.max_speed_mps)
        # Rows: the left neighbour lane, the ego's, the right one (SUMO counts from the right).
        lane_rows = {ego.lane_index + 1: 0, ego.lane_index: 1, ego.lane_index - 1: 2}
        edges = self.road.network.edges
        ego_lanes = view.lane_count
        grid = np.zeros((3, 3, self.bins))
        projected = v * np.cos(h - ego_h)  # along the ego's own direction, as highway-env
        for i in range(len(nb)):
            if math.cos(h[i]) <= 0.0:
                continue  # against the road: the other carriageway
            road_id = nb.road_ids[i]
            same_layout = road_id == ego.road_id or (
                road_id in edges and edges[road_id].lane_count == ego_lanes)
            if same_layout:
                if int(nb.lane_index[i]) not in lane_rows:
                    continue
                rows = [lane_rows[int(nb.lane_index[i])]]
            else:  # a road with other lanes (a ramp, a junction): any lane may be hit
                rows = [0, 1, 2]
            margin = (nb.length_m[i] + ego.length_m) / 2
            for s, ego_speed in enumerate(speeds):
                if ego_speed == v[i]:
                    continue
                for offset, cost in ((0.0, 1.0), (-margin, 0.5), (margin, 0.5)):
                    ttc = (x[i] + offset) / _not_zero(ego_speed - projected[i])
                    if ttc < 0:
                        continue
                    for t in (int(ttc / self.dt), math.ceil(ttc / self.dt)):
                        if 0 <= t < self.bins:
                            grid[s, rows, t] = np.maximum(grid[s, rows, t], cost)
        for lane, row in lane_rows.items():
            if not 0 <= lane < ego_lanes:
                grid[:, row, :] = 1.0
        return grid.astype(np.float32)


def _not_zero(x: float, eps: float = 1e-2) -> float:
    if abs(x) > eps:
        return x
    return eps if x >= 0 else -eps


def highway_parts(cfg: ObservationConfig, road: RoadFrame, decision_interval_s: float,
                  speed_step_mps: float) -> list:
    """The highway-env parts the scenario enables, in a fixed order."""
    parts: list = []
    if cfg.kinematics:
        parts.append(KinematicsObservation(cfg, road))
    if cfg.occupancy_grid:
        parts.append(OccupancyGridObservation(cfg, road))
    if cfg.time_to_collision:
        parts.append(TimeToCollisionObservation(cfg, road, decision_interval_s, speed_step_mps))
    return parts
