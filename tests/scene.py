"""Hand-made scenes for tests: an ego and its neighbours placed by their centres."""

from __future__ import annotations

import math

import numpy as np

from lanesim.sumo import EgoState, Neighbours

EGO_LEN_M, EGO_WIDTH_M = 5.0, 1.8


def ego_at(centre_xy, angle_deg: float) -> EgoState:
    """An ego whose centre is at ``centre_xy`` (EgoState itself holds the front bumper)."""
    h = math.radians(angle_deg)
    return EgoState(
        x_m=centre_xy[0] + math.sin(h) * EGO_LEN_M / 2,
        y_m=centre_xy[1] + math.cos(h) * EGO_LEN_M / 2,
        angle_deg=angle_deg, speed_mps=25.0, length_m=EGO_LEN_M, width_m=EGO_WIDTH_M,
        lane_index=1, lane_id="e_1", road_id="e", lane_pos_m=0.0, lateral_offset_m=0.0,
        odometer_m=0.0, leader_id=None, leader_gap_m=math.inf)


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
