"""Ray sensor: known distances to hand-placed vehicles and to the road's edges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanesim.core.errors import LanesimError
from lanesim.observe.sensor import RaySensor
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import Neighbours
from tests.scene import ego_at, egos_in_traffic, relative, vehicles

RANGE_M = 100.0
LANE_W = 3.2
CAR_LEN, CAR_WID = 5.0, 1.8




def ray_towards(ahead_m: float, left_m: float, rays: int = 360) -> int:
    """Index of the ray nearest to a point of the ego frame (clockwise from the heading)."""
    clockwise_deg = math.degrees(math.atan2(-left_m, ahead_m)) % 360.0
    return round(clockwise_deg / (360.0 / rays)) % rays


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 137.0, 300.0])
def test_car_ahead_one_lane_left(heading_deg):
    ego = ego_at((512.0, -77.0), heading_deg)
    car = vehicles((relative(ego, 20.0, LANE_W), heading_deg, CAR_LEN, CAR_WID))
    reading = RaySensor().read(ego, car)
    assert reading.shape == (360,) and reading.dtype == np.float32
    i = ray_towards(20.0, LANE_W)
    assert i == 351  # atan2(3.2, 20) = 9.1° left of the heading
    # Ray i hits the car's rear face, 17.5 m ahead, at i° clockwise from the heading.
    ray_deg = math.radians(i)
    near_face_m = 20.0 - CAR_LEN / 2
    lateral_at_face = near_face_m * math.tan(ray_deg)
    assert LANE_W - CAR_WID / 2 < -lateral_at_face < LANE_W + CAR_WID / 2
    assert reading[i] * RANGE_M == pytest.approx(near_face_m / math.cos(ray_deg), abs=0.2)
    # Straight ahead passes to the car's right; everything else is free too.
    assert reading[0] == 1.0
    assert (reading < 1.0).sum() < 15


def test_vehicle_directly_behind_is_hit_by_ray_180():
    ego = ego_at((100.0, 50.0), 90.0)
    reading = RaySensor().read(ego, vehicles((relative(ego, -15.0, 0.0), 90.0, 12.0, 2.5)))
    assert reading[180] * RANGE_M == pytest.approx(15.0 - 6.0, abs=1e-4)  # its front face
    assert reading[0] == 1.0 and reading[90] == 1.0 and reading[270] == 1.0


def test_side_and_rotated_vehicles():
    ego = ego_at((0.0, 0.0), 0.0)
    # A car 10 m to the right driving away to the east: its rear face is 7.5 m away.
    reading = RaySensor().read(ego, vehicles(((10.0, 0.0), 90.0, CAR_LEN, CAR_WID)))
    assert reading[90] * RANGE_M == pytest.approx(10.0 - CAR_LEN / 2, abs=1e-4)
    # A car 10 m to the left driving alongside: its right side is half its width nearer.
    reading = RaySensor().read(ego, vehicles(((-10.0, 0.0), 0.0, CAR_LEN, CAR_WID)))
    assert reading[270] * RANGE_M == pytest.approx(10.0 - CAR_WID / 2, abs=1e-4)


def test_nearest_obstacle_wins_and_shadows_the_far_one():
    ego = ego_at((0.0, 0.0), 0.0)
    scene = vehicles(((0.0, 40.0), 0.0, CAR_LEN, CAR_WID), ((0.0, 20.0), 0.0, CAR_LEN, CAR_WID))
    assert RaySensor().read(ego, scene)[0] * RANGE_M == pytest.approx(17.5, abs=1e-4)


def test_nothing_around_reads_free():
    ego = ego_at((0.0, 0.0), 45.0)
    sensor = RaySensor()
    assert (sensor.read(ego, Neighbours.empty()) == 1.0).all()
    assert (sensor.read(ego, None) == 1.0).all()
    far = vehicles(((0.0, 130.0), 0.0, CAR_LEN, CAR_WID))  # beyond the 100 m range
    assert (sensor.read(ego, far) == 1.0).all()


def test_ego_inside_a_vehicle_reads_zero():
    ego = ego_at((0.0, 0.0), 0.0)
    overlapping = vehicles(((0.5, 1.0), 10.0, CAR_LEN, CAR_WID))
    assert (RaySensor().read(ego, overlapping) == 0.0).all()


def test_ray_count_and_range_scale():
    ego = ego_at((0.0, 0.0), 0.0)
    behind = vehicles(((0.0, -30.0), 0.0, CAR_LEN, CAR_WID))
    reading = RaySensor(rays=8, range_m=50.0).read(ego, behind)
    assert reading.shape == (8,)
    assert reading[4] * 50.0 == pytest.approx(27.5, abs=1e-4)  # ray 4 of 8 = 180°


@pytest.fixture(scope="module")
def straight(straight_net) -> RoadNetwork:
    return RoadNetwork(straight_net)  # edge 'e' heading east, 3 lanes of 3.2 m


def test_road_edges_stop_lateral_rays(straight):
    lane_y = straight.edges["e"].lanes[1].shape[0, 1]  # the middle lane
    ego = ego_at((1000.0, lane_y), 90.0)
    edge_m = 1.5 * LANE_W  # from the middle lane's centre to either outer edge
    with_edges = RaySensor(road_edges=True, network=straight).read(ego, None)
    assert with_edges[90] * RANGE_M == pytest.approx(edge_m, abs=1e-3)  # right: south edge
    assert with_edges[270] * RANGE_M == pytest.approx(edge_m, abs=1e-3)
    assert with_edges[45] * RANGE_M == pytest.approx(edge_m / math.sin(math.radians(45)),
                                                     abs=1e-3)
    assert with_edges[0] == 1.0 and with_edges[180] == 1.0  # along the road: free
    # Dashed lane lines are not obstacles; without road edges the same rays are free.
    assert (RaySensor(network=straight).read(ego, None) == 1.0).all()
    # Vehicles closer than the edge still win.
    car = vehicles((relative(ego, 0.0, LANE_W), 90.0, CAR_LEN, CAR_WID))
    both = RaySensor(road_edges=True, network=straight).read(ego, car)
    assert both[270] * RANGE_M == pytest.approx(LANE_W - CAR_WID / 2, abs=1e-3)


def test_road_edges_after_moving_far(straight):
    sensor = RaySensor(road_edges=True, network=straight)
    lane_y = straight.edges["e"].lanes[0].shape[0, 1]  # the right lane
    for x in (50.0, 1000.0, 1950.0, 1000.0):  # crosses many cached cells and back
        reading = sensor.read(ego_at((x, lane_y), 90.0), None)
        assert reading[90] * RANGE_M == pytest.approx(0.5 * LANE_W, abs=1e-3)
        assert reading[270] * RANGE_M == pytest.approx(2.5 * LANE_W, abs=1e-3)


def test_road_edges_need_a_network():
    with pytest.raises(LanesimError, match="network"):
        RaySensor(road_edges=True)


def test_many_egos_read_at_once_equal_one_by_one(straight):
    """prefetch() (one SUMO, many egos): the readings of read(), bit for bit, for egos
    with vehicles around, nothing around, inside a vehicle and on the road's edges."""
    lane_y = straight.edges["e"].lanes[1].shape[0, 1]
    pairs = egos_in_traffic(lane_y, np.random.default_rng(7), per_ego=2, reach_m=60.0,
                            left_m=8.0, length_m=CAR_LEN, width_m=CAR_WID)
    inside = ego_at((1800.0, lane_y), 90.0)
    pairs.append((inside, vehicles(((1800.5, lane_y), 90.0, CAR_LEN, CAR_WID))))
    for edges in (False, True):
        one_by_one = RaySensor(road_edges=edges, network=straight)
        at_once = RaySensor(road_edges=edges, network=straight)
        expected = [one_by_one.read(ego, nb) for ego, nb in pairs]
        at_once.prefetch(pairs)
        got = [at_once.read(ego, nb) for ego, nb in pairs]
        assert not at_once._fetched  # each reading taken once
        for e, g in zip(expected, got, strict=True):
            assert np.array_equal(e, g)
        assert (got[-1] == 0.0).all() and (got[0] == 1.0).all() != edges
