"""Reading an ego's subscription results: its :class:`EgoState` and its neighbours.

The TraCI variable ids are spelled out (as in ``traci.constants``) so that reading the
results does not depend on which backend module is loaded.
"""

from __future__ import annotations

import math

import numpy as np

from lanesim.sim.sumo.types import EgoState, Neighbours

SPEED, POSITION, ANGLE, LENGTH, WIDTH = 0x40, 0x42, 0x43, 0x44, 0x4D
TYPE, ROAD_ID, LANE_ID, LANE_INDEX, LANE_POSITION = 0x4F, 0x50, 0x51, 0x52, 0x56
DISTANCE, LATERAL_LANE_POSITION, LEADER = 0x84, 0xB8, 0x68
CMD_GET_VEHICLE_VARIABLE = 0xA4

#: What the ego's context subscription asks of every neighbour each step. A vehicle's
#: length, width and type never change: they are read once, when it first comes into
#: range (:meth:`Simulation._shapes`), not every step (28 µs a decision,
#: benchmarks/bench_sumo_share.py).
NEIGHBOUR_VARS = [POSITION, ANGLE, SPEED, LANE_INDEX, ROAD_ID, LANE_POSITION]
EGO_VARS = [POSITION, ANGLE, SPEED, LENGTH, WIDTH, LANE_INDEX, ROAD_ID, LANE_ID,
             LANE_POSITION, LATERAL_LANE_POSITION, DISTANCE]


def ego_state(own: dict | None) -> EgoState | None:
    """The ego's state from its own subscription's results; None when there are none
    (it left the network, or is mid-teleport)."""
    if not own or POSITION not in own:
        return None
    leader = own.get(LEADER)
    leader_id, leader_gap = (leader if leader and leader[0] else (None, math.inf))
    x, y = own[POSITION]
    return EgoState(
        x_m=x, y_m=y, angle_deg=own[ANGLE], speed_mps=own[SPEED],
        length_m=own[LENGTH], width_m=own[WIDTH], lane_index=own[LANE_INDEX],
        lane_id=own[LANE_ID], road_id=own[ROAD_ID], lane_pos_m=own[LANE_POSITION],
        lateral_offset_m=own[LATERAL_LANE_POSITION], odometer_m=own[DISTANCE],
        leader_id=leader_id, leader_gap_m=float(leader_gap),
    )


def neighbours(context: dict, shapes: dict[str, tuple[float, float, str]]) -> Neighbours:
    """The vehicles of an ego's context subscription (``shapes``: their length, width and
    type) as :class:`Neighbours`, sorted by id."""
    if not context:
        return Neighbours.empty()
    ids = tuple(sorted(context))  # sorted: the same order on every run
    rows, road_ids, type_ids = [], [], []
    for vid in ids:
        r = context[vid]
        x, y = r[POSITION]
        length, width, type_id = shapes[vid]
        rows.append((x, y, r[ANGLE], r[SPEED], length, width, r[LANE_POSITION],
                     r[LANE_INDEX]))
        road_ids.append(r[ROAD_ID])
        type_ids.append(type_id)
    table = np.array(rows, dtype=float).T.copy()  # one row per quantity
    return Neighbours(ids=ids, front_xy_m=np.ascontiguousarray(table[:2].T),
                      angle_deg=table[2],
                      speed_mps=table[3], length_m=table[4], width_m=table[5],
                      lane_pos_m=table[6], lane_index=table[7].astype(int),
                      road_ids=tuple(road_ids), type_ids=tuple(type_ids))
