"""The SUMO backend against real SUMO (libsumo in-process, TraCI for one check)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lanesim.core.errors import LanesimError, SumoError
from lanesim.sim.sumo import SecondSimulationWarning, Simulation, SumoConfig, sumo_version


def route_file(folder: Path, vehicles: str) -> Path:
    path = folder / "test.rou.xml"
    path.write_text(
        '<routes><vType id="car" length="5" maxSpeed="30" sigma="0"/>'
        '<vType id="ego" length="5" maxSpeed="36" sigma="0" color="1,0,0"/>'
        f'<route id="r" edges="e"/>{vehicles}</routes>')
    return path


@pytest.fixture
def sim():
    simulation = Simulation()
    yield simulation
    simulation.close()


def config(net: Path, routes: Path, seed: int = 1) -> SumoConfig:
    return SumoConfig(net_file=net, route_files=(routes,), seed=seed)


def test_start_step_load_close_cycles(sim, straight_net, tmp_path):
    routes = route_file(tmp_path, '<flow id="f" route="r" begin="0" end="100" period="2"/>')
    for _ in range(3):
        sim.start(config(straight_net, routes))  # first: start; then: load
        assert sim.time_s == 0.0
        sim.advance(50)
        assert sim.time_s == pytest.approx(5.0)
    sim.close()
    sim.close()  # idempotent
    assert not sim.running
    sim.start(config(straight_net, routes))  # a closed Simulation can start again
    assert sim.time_s == 0.0


def test_version_is_the_pinned_wheel():
    assert sumo_version().startswith("1.28")


def test_neighbourhood_read_gives_relative_positions(sim, straight_net, tmp_path):
    # A car 50 m ahead on the lane to the ego's left; the road runs east, lanes 3.2 m.
    routes = route_file(tmp_path, '<vehicle id="left" type="car" route="r" depart="0" '
                        'departLane="2" departPos="150" departSpeed="0"/>')
    sim.start(config(straight_net, routes))
    snap = sim.add_ego("ego", ("e",), "ego", 1, 100.0)
    assert snap.ego.lane_index == 1
    assert snap.ego.angle_deg == pytest.approx(90.0)
    assert snap.neighbours.ids == ("left",)
    dx, dy = snap.neighbours.front_xy_m[0] - (snap.ego.x_m, snap.ego.y_m)
    assert dx == pytest.approx(150.0 - snap.ego.lane_pos_m, abs=0.01)
    assert dy == pytest.approx(3.2, abs=0.01)  # one lane to the left of an eastbound car
    assert snap.neighbours.lane_index[0] == 2
    assert snap.neighbours.length_m[0] == 5.0


def test_ego_changes_lane_both_ways(sim, straight_net, tmp_path):
    sim.start(config(straight_net, route_file(tmp_path, "")))
    sim.add_ego("ego", ("e",), "ego", 1, 50.0)
    sim.set_control("sumo")
    sim.change_lane(+1, 5.0)
    snap = sim.advance(40)
    assert snap.ego.lane_index == 2
    sim.change_lane(-1, 5.0)
    snap = sim.advance(40)
    assert snap.ego.lane_index == 1
    sim.change_lane(-1, 5.0)
    snap = sim.advance(40)
    assert snap.ego.lane_index == 0


@pytest.mark.parametrize(("safety", "expect_collision"), [("none", True), ("sumo", False)])
def test_forced_rear_end(sim, straight_net, tmp_path, safety, expect_collision):
    routes = route_file(tmp_path, '<vehicle id="slow" type="car" route="r" depart="0" '
                        'departLane="1" departPos="120" departSpeed="0"/>')
    sim.start(config(straight_net, routes))
    sim.add_ego("ego", ("e",), "ego", 1, 50.0)
    sim.set_control(safety)
    sim.set_target_speed(25.0)
    collisions = []
    for _ in range(40):
        snap = sim.advance(5)
        collisions += snap.collisions
    assert bool(collisions) is expect_collision
    if expect_collision:
        assert collisions[0].other_id == "slow"
        assert collisions[0].ego_is_collider


def test_one_libsumo_simulation_per_process(sim, straight_net, tmp_path):
    sim.start(config(straight_net, route_file(tmp_path, "")))
    with pytest.raises(LanesimError, match="one simulation per process"):
        Simulation(backend="libsumo").start(config(straight_net, route_file(tmp_path, "")))


def test_auto_backend_takes_libsumo_then_traci_and_closing_frees_libsumo(straight_net,
                                                                         tmp_path):
    routes = route_file(tmp_path, '<flow id="f" route="r" begin="0" end="100" period="3"/>')
    first, second, third = Simulation(), Simulation(), Simulation()
    try:
        first.start(config(straight_net, routes, seed=7))
        assert first.backend == "libsumo"
        with pytest.warns(SecondSimulationWarning, match="TraCI"):
            second.start(config(straight_net, routes, seed=7))
        assert second.backend == "traci"
        # Both run side by side, each its own traffic, and give the same state.
        first.advance(100)
        second.advance(100)
        assert first.time_s == second.time_s == pytest.approx(10.0)
        assert first.api.vehicle.getIDList() == second.api.vehicle.getIDList()
        second.start(config(straight_net, routes, seed=8))  # a reset keeps TraCI
        assert second.backend == "traci"
        first.close()
        third.start(config(straight_net, routes))
        assert third.backend == "libsumo"  # the closed one freed libsumo
    finally:
        for s in (first, second, third):
            s.close()


def test_sumo_errors_carry_sumos_message(sim, tmp_path, straight_net):
    bad = route_file(tmp_path, '<vehicle id="v" type="nope" route="r" depart="0"/>')
    with pytest.raises(SumoError, match="nope"):
        sim.start(config(straight_net, bad))
    assert not sim.running


def test_traci_backend_runs_the_same_traffic(straight_net, tmp_path):
    routes = route_file(tmp_path, '<flow id="f" route="r" begin="0" end="100" period="3"/>')
    results = []
    for backend in ("libsumo", "traci"):
        with Simulation(backend=backend) as s:
            s.start(config(straight_net, routes, seed=7))
            snap = s.add_ego("ego", ("e",), "ego", 0, 10.0)
            s.set_control("sumo_driver")
            snap = s.advance(100)
            results.append((round(snap.ego.x_m, 6), snap.neighbours.ids))
    assert results[0] == results[1]


def test_a_long_run_forgets_old_neighbours_sizes_and_reads_them_again(sim, straight_net,
                                                                       tmp_path, monkeypatch):
    import lanesim.sim.sumo.simulation as simulation

    vehicles = "".join(f'<vehicle id="v{i}" type="car" route="r" depart="0" '
                       f'departPos="{20 + 12 * i}"/>' for i in range(4))
    sim.start(config(straight_net, route_file(tmp_path, vehicles)))
    sim.add_ego("ego", ("e",), "ego", 0, 5.0)
    snap = sim.advance(1)
    seen = len(snap.neighbours)
    assert seen >= 2 and len(sim._shape_cache) == seen
    monkeypatch.setattr(simulation, "SHAPE_CACHE_MAX", 1)  # already past it: cleared
    snap = sim.advance(1)
    assert len(sim._shape_cache) == len(snap.neighbours)  # read again, those in range
    assert snap.neighbours.length_m.tolist() == [5.0] * len(snap.neighbours)
