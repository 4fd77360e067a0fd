"""Hand-placed egos and vehicles on the bundled roads, for lane detection tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanesim.network import RoadNetwork
from lanesim.render import BirdsEyeRenderer
from lanesim.roads import bundled_net_path
from lanesim.sumo import EgoState

EGO_LEN, EGO_WID = 4.5, 1.8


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


def ego_at(centre_xy, angle_deg: float, lane_index: int = 1, lane_id: str = "e1_1",
           road_id: str = "e1") -> EgoState:
    """An ego whose centre is at ``centre_xy`` (EgoState holds the front bumper)."""
    h = math.radians(angle_deg)
    return EgoState(
        x_m=float(centre_xy[0]) + math.sin(h) * EGO_LEN / 2,
        y_m=float(centre_xy[1]) + math.cos(h) * EGO_LEN / 2, angle_deg=angle_deg,
        speed_mps=30.0, length_m=EGO_LEN, width_m=EGO_WID, lane_index=lane_index,
        lane_id=lane_id, road_id=road_id, lane_pos_m=0.0, lateral_offset_m=0.0,
        odometer_m=0.0, leader_id=None, leader_gap_m=math.inf)


def ego_on_lane(network: RoadNetwork, lane_id: str, s_m: float, left_m: float = 0.0
                ) -> EgoState:
    centre, heading = pose_on_lane(network, lane_id, s_m, left_m)
    lane = network.lane(lane_id)
    return ego_at(centre, heading, lane.index, lane_id, lane.edge_id)




@pytest.fixture(scope="session")
def highway3() -> RoadNetwork:
    return RoadNetwork(bundled_net_path("highway3"))


@pytest.fixture(scope="session")
def curved() -> RoadNetwork:
    return RoadNetwork(bundled_net_path("highway4_curved"))


@pytest.fixture(scope="session")
def lanedrop() -> RoadNetwork:
    return RoadNetwork(bundled_net_path("lanedrop"))


@pytest.fixture(scope="session")
def highway3_renderer(highway3) -> BirdsEyeRenderer:
    return BirdsEyeRenderer(highway3)
