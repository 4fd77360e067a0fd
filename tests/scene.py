"""Hand-made scenes for tests: an ego and its neighbours placed by their centres.

:func:`ego_at` is the one way tests make an ego; :func:`road_ego_at` and
:func:`ego_on_lane` place it on a bundled road's lanes (the lane-detection tests).
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import EgoState, Neighbours

EGO_LEN_M, EGO_WIDTH_M = 5.0, 1.8


def ego_at(centre_xy, angle_deg: float, lane_index: int = 1, lane_id: str = "e_1",
           road_id: str = "e", *, length_m: float = EGO_LEN_M, speed_mps: float = 25.0
           ) -> EgoState:
    """An ego whose centre is at ``centre_xy`` (EgoState itself holds the front bumper)."""
    h = math.radians(angle_deg)
    return EgoState(
        x_m=float(centre_xy[0]) + math.sin(h) * length_m / 2,
        y_m=float(centre_xy[1]) + math.cos(h) * length_m / 2,
        angle_deg=angle_deg, speed_mps=speed_mps, length_m=length_m, width_m=EGO_WIDTH_M,
        lane_index=lane_index, lane_id=lane_id, road_id=road_id, lane_pos_m=0.0,
        lateral_offset_m=0.0, odometer_m=0.0, leader_id=None, leader_gap_m=math.inf)


#: An ego on a bundled road's first edge ``e1``: a 4.5 m car at 30 m/s.
road_ego_at = partial(ego_at, lane_id="e1_1", road_id="e1", length_m=4.5, speed_mps=30.0)


def pose_on_lane(network: RoadNetwork, lane_id: str, s_m: float, left_m: float = 0.0
                 ) -> tuple[np.ndarray, float]:
    """World point ``s_m`` along a lane's centre line, ``left_m`` to its left, and the
    lane's heading there (SUMO degrees: 0 north, clockwise)."""
    shape = network.lane(lane_id).shape
    seg = np.diff(shape, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg_len)])
    i = int(np.clip(np.searchsorted(arc, s_m) - 1, 0, len(seg) - 1))
    d = seg[i] / seg_len[i]
    p = shape[i] + d * (s_m - arc[i]) + np.array([-d[1], d[0]]) * left_m
    return p, math.degrees(math.atan2(d[0], d[1]))


def ego_on_lane(network: RoadNetwork, lane_id: str, s_m: float, left_m: float = 0.0
                ) -> EgoState:
    """A :func:`road_ego_at` ego ``s_m`` along ``lane_id``, ``left_m`` left of its centre."""
    centre, heading = pose_on_lane(network, lane_id, s_m, left_m)
    lane = network.lane(lane_id)
    return road_ego_at(centre, heading, lane_index=lane.index, lane_id=lane_id,
                       road_id=lane.edge_id)


def relative(ego: EgoState, ahead_m: float, left_m: float) -> tuple[float, float]:
    """World point ``ahead_m`` in front of and ``left_m`` left of the ego's centre."""
    h = math.radians(ego.angle_deg)
    cx, cy = ego.centre_m
    return (cx + ahead_m * math.sin(h) - left_m * math.cos(h),
            cy + ahead_m * math.cos(h) + left_m * math.sin(h))


def vehicles(*specs) -> Neighbours:
    """Neighbours from (centre_xy, angle_deg, length_m, width_m[, type_id]) tuples."""
    n = len(specs)
    centre = np.array([s[0] for s in specs], dtype=float).reshape(n, 2)
    angle = np.array([s[1] for s in specs], dtype=float)
    length = np.array([s[2] for s in specs], dtype=float)
    front = centre + np.stack([np.sin(np.radians(angle)), np.cos(np.radians(angle))], 1) \
        * length[:, None] / 2
    return Neighbours(
        ids=tuple(f"v{i}" for i in range(n)), front_xy_m=front, angle_deg=angle,
        speed_mps=np.zeros(n), length_m=length,
        width_m=np.array([s[3] for s in specs], dtype=float),
        lane_index=np.zeros(n, dtype=int), lane_pos_m=np.zeros(n),
        road_ids=("e",) * n, type_ids=tuple(s[4] if len(s) > 4 else "car" for s in specs))


def egos_in_traffic(lane_y: float, rng: np.random.Generator, *, per_ego: int, reach_m: float,
                    left_m: float, length_m: float, width_m: float,
                    types: tuple[str, ...] = ("car",)) -> list[tuple[EgoState, Neighbours | None]]:
    """Six egos 200 m apart along a road heading east (centre line at ``lane_y``), ego
    *k* with ``k · per_ego`` vehicles within ``reach_m`` ahead or behind and ``left_m``
    to either side (types in turn), the first with none: many egos' inputs at once."""
    pairs = []
    for k in range(6):
        ego = ego_at((300.0 + 200.0 * k, lane_y + rng.uniform(-1, 1)), 90.0 + rng.uniform(-5, 5))
        around = [(relative(ego, rng.uniform(-reach_m, reach_m), rng.uniform(-left_m, left_m)),
                   90.0 + rng.uniform(-10, 10), length_m, width_m, types[j % len(types)])
                  for j in range(k * per_ego)]
        pairs.append((ego, vehicles(*around) if around else None))
    return pairs
