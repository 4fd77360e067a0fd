"""KPIs on situations built in real SUMO, with known answers."""

from __future__ import annotations

from pathlib import Path

import pytest

from lanesim.env import LanesimEnv
from lanesim.env.actions import Action
from lanesim.env.kpi import KpiTracker
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import Simulation, SumoConfig

ROUTES = ('<routes><vType id="car" length="5" maxSpeed="30" sigma="0"/>'
          '<vType id="slowcar" length="5" maxSpeed="10" sigma="0"/>'
          '<vType id="ego" length="5" maxSpeed="36" sigma="0"/><route id="r" edges="e"/>'
          '{}</routes>')


def drive(net: Path, tmp_path: Path, vehicles: str, ego_lane: int, control: str,
          target_speed: float | None, seconds: float) -> dict:
    rou = tmp_path / "kpi.rou.xml"
    rou.write_text(ROUTES.format(vehicles))
    kpi = KpiTracker(RoadNetwork(net), ("e",))
    with Simulation() as sim:
        sim.start(SumoConfig(net, (rou,), seed=1))
        kpi.start(sim.add_ego("ego", ("e",), "ego", ego_lane, 50.0))
        sim.set_control(control)
        if target_speed is not None:
            sim.set_target_speed(target_speed)
        for _ in range(int(seconds / 0.5)):
            snap = sim.advance(5)
            kpi.update(snap)
            if snap.ego is None:
                break
    return kpi.row()


def test_sumo_driver_overtakes_one_slow_vehicle(straight_net, tmp_path):
    # A car at 10 m/s 100 m ahead in the ego's lane; SUMO's driver passes it on the left.
    row = drive(straight_net, tmp_path,
                '<vehicle id="slow" type="slowcar" route="r" depart="0" departLane="0" '
                'departPos="150" departSpeed="10"/>', ego_lane=0, control="sumo_driver",
                target_speed=None, seconds=40)
    assert row["overtakes"] == 1
    assert row["overtaken_by"] == 0
    assert row["lane_changes"] >= 1


def test_being_overtaken_counts(straight_net, tmp_path):
    # The ego holds 10 m/s in lane 0; a 25 m/s car starting behind it in lane 1 passes it.
    row = drive(straight_net, tmp_path,
                '<vehicle id="fast" type="car" route="r" depart="0" departLane="1" '
                'departPos="5" departSpeed="25"/>', ego_lane=0, control="sumo",
                target_speed=10.0, seconds=30)
    assert (row["overtakes"], row["overtaken_by"]) == (0, 1)
    assert row["lane_changes"] == 0


@pytest.mark.sumo
def test_onramp_geometry_changes_the_lane_index_without_a_lane_change():
    # Main-road lane 0 becomes lane 1 of the 4-lane merge section and lane 0 again after.
    with LanesimEnv("onramp/default", ego_driver="sumo_keep_lane", overrides={
        "traffic": {"density_veh_h_lane": 0.0, "source_density_veh_h_lane": {"ramp": 0.0},
                    "warmup_s": 0.0},
        "ego": {"start_lane": 0}, "episode": {"duration_s": 200.0},
        "observation": {"image": False, "sensor": False}}) as env:
        env.reset(seed=0)
        lanes = set()
        while True:
            _, _, terminated, truncated, info = env.step(Action.IDLE)
            lanes.add((env._ego.road_id, info["lane_index"]))
            if terminated or truncated:
                break
    assert ("merge", 1) in lanes and ("e2", 0) in lanes
    assert info["reason"] == "arrived"
    assert info["kpi"]["lane_changes"] == 0


@pytest.mark.sumo
def test_a_lane_change_by_the_agent_counts_one():
    with LanesimEnv("highway3/light", overrides={
        "traffic": {"density_veh_h_lane": 0.0, "warmup_s": 0.0}, "ego": {"start_lane": 0},
        "episode": {"duration_s": 10.0}, "observation": {"image": False, "sensor": False}}) as env:
        env.reset(seed=0)
        actions = [Action.LANE_LEFT] + [Action.IDLE] * 30
        for a in actions:
            _, _, terminated, truncated, info = env.step(a)
            if terminated or truncated:
                break
    assert info["kpi"]["lane_changes"] == 1
    assert info["lane_index"] == 1


def drive_faster_until_done(safety: str, duration_s: float) -> tuple[bool, dict]:
    """Hold FASTER from the right lane of highway3/dense until the episode ends."""
    with LanesimEnv("highway3/dense", overrides={
        "ego": {"safety": safety, "start_lane": 0}, "episode": {"duration_s": duration_s},
        "observation": {"image": False, "sensor": False}}) as env:
        env.reset(seed=0)
        while True:
            _, _, terminated, truncated, info = env.step(Action.FASTER)
            if terminated or truncated:
                return terminated, info


@pytest.mark.sumo
def test_forced_crash_in_safety_none_ends_the_episode():
    terminated, info = drive_faster_until_done("none", 120.0)
    assert terminated and info["reason"] == "collision"
    assert info["kpi"]["collisions"] == 1
    assert info["reward_terms"]["collision"] == pytest.approx(-10.0)


@pytest.mark.sumo
def test_same_manoeuvre_in_safety_sumo_does_not_crash():
    _, info = drive_faster_until_done("sumo", 60.0)
    assert info["reason"] == "timeout" and info["kpi"]["collisions"] == 0
