"""highway-env's observation types on hand-made scenes: known vehicles → known arrays.

The road: the straight 3-lane test road 'e' heading east (lanes 3.2 m wide; lane 0,
SUMO's rightmost, at y = −8.0). The road frame: x east (forward), y south (right).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from lanesim.core.scenario import ObservationConfig
from lanesim.env import LanesimEnv
from lanesim.observe.highway_types import (
    KinematicsObservation,
    OccupancyGridObservation,
    RoadFrame,
    TimeToCollisionObservation,
)
from lanesim.observe.stacks import DecisionView
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import Snapshot
from tests.scene import ego_at, vehicles

LANE_Y = {0: -8.0, 1: -4.8, 2: -1.6}  # lane centres of the test road
EGO_X = 500.0


@pytest.fixture(scope="module")
def road(straight_net) -> RoadFrame:
    return RoadFrame(RoadNetwork(straight_net), ("e",))


def scene(specs, ego_lane: int = 1, ego_angle_deg: float = 90.0):
    """``specs``: (ahead_m, lane, speed_mps, angle_deg) per vehicle; the ego at 25 m/s."""
    ego = dataclasses.replace(ego_at((EGO_X, LANE_Y[ego_lane]), ego_angle_deg),
                              lane_index=ego_lane, lane_id=f"e_{ego_lane}",
                              lane_pos_m=EGO_X, speed_mps=25.0)
    nb = vehicles(*[((EGO_X + ahead, LANE_Y[lane]), angle, 5.0, 1.8)
                    for ahead, lane, _, angle in specs])
    nb = dataclasses.replace(nb, speed_mps=np.array([s[2] for s in specs], float),
                             lane_index=np.array([s[1] for s in specs], int))
    return DecisionView(snapshot=Snapshot(0.0, ego, nb), ego=ego, target_speed_mps=25.0,
                        max_speed_mps=36.0, lane_count=3, lane_width_m=3.2,
                        lane_change_in_progress=False, frame=lambda: None)


def test_kinematics_rows_follow_highway_env(road):
    view = scene([
        (30.0, 1, 20.0, 90.0),    # A: same lane, ahead, slower
        (-8.0, 2, 30.0, 90.0),    # B: left lane, just behind (within 2 ego lengths)
        (60.0, 0, 25.0, 100.0),   # C: right lane, heading 10° to the right
        (-50.0, 1, 25.0, 90.0),   # D: far behind: not seen without see_behind
        (250.0, 1, 25.0, 90.0),   # E: beyond the 200 m perception distance
    ])
    obs = KinematicsObservation(ObservationConfig(kinematics=True), road)
    got = obs.observe(view)
    assert got.shape == (15, 7) and got.dtype == np.float32
    assert obs.space().contains(got)
    c10, s10 = math.cos(math.radians(10)), math.sin(math.radians(10))
    # presence, x ÷ 200, y ÷ 12 (4 m × 3 lanes), vx ÷ 80, vy ÷ 80, cos_h, sin_h
    expected = np.zeros((15, 7))
    expected[0] = [1, 1.0, 3.2 / 12, 25 / 80, 0, 1, 0]  # the ego: x = 500 m clips to 1
    expected[1] = [1, -8 / 200, -3.2 / 12, 5 / 80, 0, 1, 0]       # B (nearest by |x|)
    expected[2] = [1, 30 / 200, 0, -5 / 80, 0, 1, 0]              # A
    expected[3] = [1, 60 / 200, 3.2 / 12, (25 * c10 - 25) / 80, 25 * s10 / 80, c10, s10]  # C
    np.testing.assert_allclose(got, expected, atol=1e-5)

    behind = KinematicsObservation(ObservationConfig(kinematics=True, see_behind=True,
                                                     vehicles_count=3,
                                                     features=("presence", "x", "heading")),
                                   road).observe(view)
    np.testing.assert_allclose(behind, [[1, 1, 0], [1, -8 / 200, 0], [1, 30 / 200, 0]],
                               atol=1e-5)


def test_kinematics_axes_are_the_roads_not_the_egos(road):
    # Mid lane change the ego points 8° left; the rows stay in road axes.
    view = scene([(30.0, 1, 20.0, 90.0)], ego_angle_deg=82.0)
    got = KinematicsObservation(ObservationConfig(kinematics=True), road).observe(view)
    h = math.radians(-8.0)
    np.testing.assert_allclose(got[0, 3:], [25 * math.cos(h) / 80, 25 * math.sin(h) / 80,
                                            math.cos(h), math.sin(h)], atol=1e-5)
    assert got[1, 2] == pytest.approx(0.0, abs=1e-6)  # same lane: y = 0 whatever the yaw


def test_occupancy_grid_cells(road):
    view = scene([(10.0, 2, 30.0, 90.0), (-20.0, 1, 20.0, 90.0), (40.0, 1, 25.0, 90.0)])
    obs = OccupancyGridObservation(ObservationConfig(occupancy_grid=True), road)
    grid = obs.observe(view)
    assert grid.shape == (4, 11, 11) and obs.space().contains(grid)
    presence, vx, vy, on_road = grid
    expected = np.zeros((11, 11))
    # cell = floor((pos + 27.5) / 5): the ego (5, 5); ahead 10 m, 3.2 m left → (7, 4);
    # 20 m behind → (1, 5); 40 m ahead is outside the grid.
    expected[5, 5] = expected[7, 4] = expected[1, 5] = 1
    np.testing.assert_array_equal(presence, expected)
    assert vx[7, 4] == pytest.approx(5 / 80) and vx[1, 5] == pytest.approx(-5 / 80)
    assert vx[5, 5] == 0 and not vy.any()
    # The road spans ±4.8 m around the ego's lane centre: only the y = 0 column's cell
    # centres lie on it (±5 m is just off).
    road_cells = np.zeros((11, 11))
    road_cells[:, 5] = 1
    np.testing.assert_array_equal(on_road, road_cells)


def test_time_to_collision_bins(road):
    view = scene([(30.0, 1, 20.0, 90.0),   # ahead in the ego's lane, 5 m/s slower
                  (-8.0, 2, 30.0, 90.0)])  # behind in the left lane, 5 m/s faster
    obs = TimeToCollisionObservation(ObservationConfig(time_to_collision=True), road,
                                     decision_interval_s=0.5, speed_step_mps=2.0)
    grid = obs.observe(view)
    assert grid.shape == (3, 3, 20) and obs.space().contains(grid)
    expected = np.zeros((3, 3, 20))
    # Speed rows: 23, 25, 27 m/s; lane rows: left, ego, right. Collision points at the
    # centre (1) and ± the half lengths (5 m, 0.5), each in its floor and ceil bin.
    expected[0, 1, [16, 17]] = 0.5                        # 23: 25/3 = 8.3 s; 30/3 = 10 s out
    expected[1, 1, [10, 12, 14]] = [0.5, 1, 0.5]          # 25: 5, 6, 7 s
    expected[2, 1, [7, 8, 9, 10]] = [0.5, 1, 1, 0.5]      # 27: 3.6, 4.3, 5 s
    # The left-lane car, 8 m behind at 30 m/s, closes in on each hypothesis:
    expected[0, 0, [0, 1, 2, 3, 4]] = [0.5, 0.5, 1, 1, 0.5]         # 23: 0.43, 1.14, 1.86 s
    expected[1, 0, [1, 2, 3, 4, 5, 6]] = [0.5, 0.5, 1, 1, 0.5, 0.5]  # 25: 0.6, 1.6, 2.6 s
    expected[2, 0, [2, 5, 6, 8, 9]] = [0.5, 1, 1, 0.5, 0.5]          # 27: 1, 2.67, 4.33 s
    np.testing.assert_allclose(grid, expected)

    # In the right lane there is no lane to the right: that row is certain collision.
    edge = obs.observe(scene([], ego_lane=0))
    assert (edge[:, 2] == 1).all() and not edge[:, :2].any()


@pytest.mark.sumo
def test_env_with_highway_env_observations_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    with LanesimEnv("highway3/light", overrides={
        "episode": {"duration_s": 10.0},
        "observation": {"image": False, "sensor": False, "ego": False, "kinematics": True,
                        "occupancy_grid": True, "time_to_collision": True}}) as env:
        check_env(env, skip_render_check=True)
        obs, _ = env.reset(seed=4)
        assert set(obs) == {"kinematics", "occupancy_grid", "time_to_collision"}
        assert obs["kinematics"][0, 0] == 1  # the ego row
        assert obs["occupancy_grid"][0, 5, 5] == 1 and obs["occupancy_grid"][3].any()
