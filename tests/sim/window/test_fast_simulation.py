"""The fast simulation settings: warm-state resets, whole-step decisions, the traffic window."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lanesim.core.errors import LanesimError
from lanesim.core.scenario import load_scenario
from lanesim.env import LanesimEnv
from lanesim.env.actions import Action

WARM = {"episode": {"duration_s": 15.0, "step_length_s": 0.5, "reset": "warm_state",
                    "warm_states": 2},
        "traffic": {"warmup_s": 40.0}}
WINDOW = {"behind_m": 250.0, "ahead_m": 400.0}


def overrides(**sections):
    merged = {k: dict(v) for k, v in WARM.items()}
    for k, v in sections.items():
        merged.setdefault(k, {}).update(v)
    return merged


def body(state: bytes) -> bytes:
    return state[state.index(b"<snapshot"):]


def kpi_row(env: LanesimEnv, seed: int) -> dict:
    env.reset(seed=seed)
    while True:
        _, _, terminated, truncated, info = env.step(Action.IDLE)
        if terminated or truncated:
            row = dict(info["kpi"])
            row.pop("wall_time_s")
            return row


@pytest.mark.sumo
def test_warm_state_reset_repeats_per_seed_and_differs_across_seeds():
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=overrides()) as env:
        first, other, again = kpi_row(env, 3), kpi_row(env, 5), kpi_row(env, 3)
    assert first == again
    assert first != other
    # Two slots for three seeds: episodes differ by their SUMO seed even on a shared slot.
    assert first["seed"] == 3 and other["seed"] == 5


@pytest.mark.sumo
def test_a_state_built_by_one_env_is_loaded_by_the_next():
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=overrides()) as env:
        row = kpi_row(env, 8)
        state = env._traffic.warm_states.state_path(env._traffic.warm_states.slot(8))
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=overrides()) as fresh:
        assert kpi_row(fresh, 8) == row  # built by one env, loaded by the next
    assert state.is_file()


@pytest.mark.sumo
@pytest.mark.parametrize("damage", ["corrupt", "truncated", "stale record", "no record",
                                    "bad ghost rows"])
def test_a_damaged_or_stale_cached_state_is_rebuilt(damage):
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=overrides()) as env:
        expected = kpi_row(env, 4)
        warm = env._traffic.warm_states
        slot = warm.slot(4)
        state, record = warm.state_path(slot), warm.folder / f"slot{slot:04d}.json"
        good = state.read_bytes()
        if damage == "corrupt":
            state.write_bytes(good.replace(b"<vehicle ", b"<vehicle speed=\"x\" ", 3))
        elif damage == "truncated":
            state.write_bytes(good[: len(good) // 2])
        elif damage == "bad ghost rows":  # the window's vehicles left out of the state
            meta = json.loads(record.read_text())
            assert meta["ghosts"], "highway3/dense ships with the window: its states are trimmed"
            meta["ghosts"][0][1] = "far away"
            record.write_text(json.dumps(meta))
        elif damage == "stale record":
            meta = json.loads(record.read_text())
            meta["recipe"]["sumo"] = "0.0.0"
            record.write_text(json.dumps(meta))
        else:
            record.unlink()
        fresh = LanesimEnv("highway3/dense", ego_driver="sumo", overrides=overrides())
        env.close()
        try:
            assert kpi_row(fresh, 4) == expected
            # Made again, the same state (SUMO's header comment has the time in it).
            assert body(state.read_bytes()) == body(good)
            assert json.loads(record.read_text())["recipe"] == warm.recipe
        finally:
            fresh.close()


@pytest.mark.sumo
def test_with_the_window_a_warm_state_holds_the_window_and_the_rest_are_ghosts():
    full = {"warmup_s": 150.0}  # the road filled, as shipped
    whole = overrides(traffic={**full, "window": {"behind_m": 0, "ahead_m": 0}})
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=whole) as env:
        kpi_row(env, 6)
        pool = env._traffic.warm_states
        road = body(pool.state_path(pool.slot(6)).read_bytes())
    with LanesimEnv("highway3/dense", ego_driver="sumo",
                    overrides=overrides(traffic=full)) as env:
        env.reset(seed=6)
        warm = env._traffic.warm_states
        trimmed = body(warm.state_path(warm.slot(6)).read_bytes())
        record = json.loads((warm.folder / f"slot{warm.slot(6):04d}.json").read_text())
        ghosts = len(env._window._ghosts)
    assert warm.recipe["trim"]["behind_m"] == 300 and warm.recipe["trim"]["ahead_m"] == 600
    kept, everyone = trimmed.count(b"<vehicle "), road.count(b"<vehicle ")
    # The same warm-up (slot seed), most of the road taken out before saving.
    assert 0 < kept < everyone / 2
    assert kept + len(record["ghosts"]) <= everyone  # none made up (flows may wait)
    assert ghosts >= len(record["ghosts"]) // 2  # back as ghosts (far ones dropped)


@pytest.mark.parametrize("interval, step", [(0.15, 0.1), (0.75, 0.5), (0.5, 0.3), (0.2, 0.5)])
def test_a_decision_interval_that_is_not_a_whole_number_of_steps_is_refused(interval, step):
    with pytest.raises(LanesimError, match="not a whole number of SUMO steps"):
        load_scenario("highway3/dense", {"episode": {"decision_interval_s": interval,
                                                     "step_length_s": step}})


def test_the_reference_is_one_key_away():
    sc = load_scenario("highway3/dense", {"episode": {"reference": True, "step_length_s": 0.5,
                                                      "reset": "warm_state"},
                                          "traffic": {"window": WINDOW}})
    assert (sc.step_length_s, sc.steps_per_decision, sc.reset_mode, sc.window) == (
        0.1, 5, "warmup", None)
    with pytest.raises(LanesimError, match="whole number"):
        load_scenario("highway3/dense", {"episode": {"reference": True, "step_length_s": 0.25,
                                                     "decision_interval_s": 0.25}})


@pytest.mark.parametrize("window, message", [
    ({"behind_m": 300.0}, "needs both"),
    ({"behind_m": 150.0, "ahead_m": 600.0}, "at least 200 m"),
])
def test_a_window_inside_the_sensor_range_is_refused(window, message):
    with pytest.raises(LanesimError, match=message):
        load_scenario("highway3/dense", {"traffic": {"window": window}})


def _first_sightings(env: LanesimEnv, seed: int, decisions: int) -> tuple[list, set]:
    """(distance at which each vehicle was first seen after the first decision, all ids)."""
    env.reset(seed=seed)
    seen = set(env.snapshot.neighbours.ids)
    first_seen, every = [], set(seen)
    for _ in range(decisions):
        _, _, terminated, truncated, _ = env.step(Action.IDLE)
        snap = env.snapshot
        if terminated or truncated or snap.ego is None:
            break
        centres = snap.neighbours.centres_m()
        for i, vid in enumerate(snap.neighbours.ids):
            if vid not in seen:
                first_seen.append((vid, float(np.linalg.norm(centres[i] - snap.ego.centre_m))))
                seen.add(vid)
        every |= set(snap.neighbours.ids)
    return first_seen, every


@pytest.mark.sumo
def test_with_the_window_no_vehicle_appears_within_sensor_range():
    sc_overrides = overrides(traffic={"window": WINDOW, "warmup_s": 120.0},
                             episode={"duration_s": 60.0})
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=sc_overrides) as env:
        first_seen, _ = _first_sightings(env, seed=2, decisions=120)
        alive = len(env._sim.api.vehicle.getIDList())
        window = env._window
    assert first_seen, "the ego met no vehicle at all"
    # Vehicles enter the 100 m view at its edge (a decision is 0.5 s, closing
    # speeds are below 20 m/s), never inside it.
    closest = min(d for _, d in first_seen)
    assert closest > 88.0, sorted(first_seen, key=lambda x: x[1])[:3]
    assert window.inserted > 0  # ghosts did come back
    assert alive < 80  # the whole road holds ~200 vehicles at this point


@pytest.mark.sumo
def test_with_the_window_on_ramp_traffic_still_arrives_from_the_ramp():
    sc_overrides = overrides(traffic={"window": WINDOW, "warmup_s": 120.0},
                             episode={"duration_s": 60.0}, ego={"start_lane": 0})
    with LanesimEnv("onramp/default", ego_driver="sumo_keep_lane", overrides=sc_overrides) as env:
        ramp_edges = set(env.network.edges) - set(env.route)
        assert ramp_edges
        env.reset(seed=1)
        from_ramp = set()
        for _ in range(120):
            _, _, terminated, truncated, _ = env.step(Action.IDLE)
            if terminated or truncated:
                break
            nb = env.snapshot.neighbours
            from_ramp |= {v for v, road in zip(nb.ids, nb.road_ids, strict=True)
                          if road in ramp_edges}
    assert from_ramp, "no vehicle came down the ramp past the ego"


@pytest.mark.sumo
@pytest.mark.parametrize("scenario", ["highway4_curved/default", "onramp/default",
                                      "lanedrop/default", "highway3/light"])
def test_the_window_drives_every_bundled_road(scenario):
    with LanesimEnv(scenario, ego_driver="sumo", overrides=overrides(
        traffic={"window": WINDOW, "warmup_s": 90.0}, episode={"duration_s": 40.0})) as env:
        env.reset(seed=0)
        steps = 0
        while True:
            _, _, terminated, truncated, info = env.step(Action.IDLE)
            steps += 1
            if terminated or truncated:
                break
    assert info["reason"] in ("timeout", "arrived")
    assert info["kpi"]["distance_m"] > 300


def test_a_non_whole_step_interval_is_one_line_from_the_cli(run_cli, tmp_path):
    scenario = tmp_path / "odd.toml"
    scenario.write_text('[network]\nname = "highway3"\n\n[episode]\n'
                        "step_length_s = 0.1\ndecision_interval_s = 0.15\n")
    result = run_cli("run", scenario, "--out", tmp_path / "out")
    assert result.status == 2
    assert "not a whole number of SUMO steps" in result.error_line()
    assert not (tmp_path / "out").exists()


def test_ghosts_drift_to_their_lanes_speed_in_the_window():
    from lanesim.core.scenario import WindowConfig
    from lanesim.sim.ghosts import Ghosts
    from lanesim.sim.network import RoadNetwork
    from lanesim.sim.traffic import ego_route
    from lanesim.sim.window import (
        GHOST_RELAX_S,
        LANE_KEY_GROUP,
        RouteCoordinates,
        TrafficWindow,
    )

    sc = load_scenario("highway3/dense")
    net = RoadNetwork(sc.network_file)
    coords = RouteCoordinates(net, ego_route(sc, net))
    window = TrafficWindow(net, coords, WindowConfig(300.0, 600.0), keep_out_m=120.0)
    window._ghosts = ghosts = Ghosts()
    ghosts.extend([(0, 0.0, 10.0, 0, 1.0, "car"), (0, 0.0, 30.0, 1, 1.0, "truck"),
                   (0, 0.0, 20.0, 2, 1.0, "car"), (0, 0.0, 15.0, 0, 1.0, "car")],
                  {"car": 40.0, "truck": 22.0})
    key = np.array([0, 1, 2, 3 * LANE_KEY_GROUP])  # the last one is on another road
    window._relax_ghosts(key, np.zeros(4, int), {(0, 0): 25.0, (0, 1): 25.0}, dt=3.0)
    rate = 3.0 / GHOST_RELAX_S
    assert ghosts.speed_mps[0] == pytest.approx(10.0 + 15.0 * rate)  # towards lane 0's 25
    assert ghosts.speed_mps[1] == pytest.approx(30.0 - 8.0 * rate)  # its type's top: 22 m/s
    assert ghosts.speed_mps[2] == 20.0  # no vehicle in lane 2 of the window: unchanged
    assert ghosts.speed_mps[3] == 15.0  # off the ego's road: unchanged


def test_with_several_windows_a_ghost_drifts_to_its_nearest_windows_lane_speed():
    from lanesim.core.scenario import WindowConfig
    from lanesim.sim.ghosts import Ghosts, nearest_span
    from lanesim.sim.network import RoadNetwork
    from lanesim.sim.route import RouteCoordinates
    from lanesim.sim.traffic import ego_route
    from lanesim.sim.window import GHOST_RELAX_S, TrafficWindow

    sc = load_scenario("highway3/dense")
    net = RoadNetwork(sc.network_file)
    coords = RouteCoordinates(net, ego_route(sc, net))
    window = TrafficWindow(net, coords, WindowConfig(300.0, 600.0), keep_out_m=120.0)
    window._ego_s = {"ego_0": 1000.0, "ego_1": 1500.0, "ego_2": 4000.0}
    rears, fronts = window._spans()
    assert (rears, fronts) == ([700.0, 3700.0], [2100.0, 4600.0])  # the first two joined
    s = np.array([650.0, 1000.0, 2200.0, 3000.0, 5000.0, np.nan])
    nearest, distance = nearest_span(s, rears, fronts)
    assert list(nearest[:5]) == [0, 0, 0, 1, 1]
    assert list(distance[:5]) == [50.0, 0.0, 100.0, 700.0, 400.0]
    assert np.isnan(distance[5])
    window._ghosts = ghosts = Ghosts()
    ghosts.extend([(0, 0.0, 10.0, 0, 1.0, "car"), (0, 0.0, 10.0, 0, 1.0, "car")],
                  {"car": 40.0})
    window._relax_ghosts(np.array([0, 0]), np.array([0, 1]), {(0, 0): 20.0, (1, 0): 30.0},
                         dt=3.0)
    rate = 3.0 / GHOST_RELAX_S
    assert ghosts.speed_mps[0] == pytest.approx(10.0 + 10.0 * rate)
    assert ghosts.speed_mps[1] == pytest.approx(10.0 + 20.0 * rate)



def _upkeep_times(upkeep_s: float) -> tuple[float, list[float]]:
    """(the episode's start, the times after a decision at which the window put
    vehicles back) in 60 s of `sumo` driving on highway3/dense."""
    sc_overrides = overrides(traffic={"window": {**WINDOW, "upkeep_s": upkeep_s},
                                      "warmup_s": 120.0}, episode={"duration_s": 60.0})
    with LanesimEnv("highway3/dense", ego_driver="sumo", overrides=sc_overrides) as env:
        env.reset(seed=4)
        start, inserted, times = env.snapshot.time_s, env._window.inserted, []
        while True:
            _, _, terminated, truncated, _ = env.step(Action.IDLE)
            if env._window.inserted != inserted:
                inserted = env._window.inserted
                times.append(env.snapshot.time_s)
            if terminated or truncated:
                return start, times


@pytest.mark.sumo
@pytest.mark.parametrize("upkeep_s", [2.0, 4.0])
def test_the_window_takes_vehicles_out_and_back_every_upkeep_s(upkeep_s):
    start, times = _upkeep_times(upkeep_s)
    assert len(times) >= 3, times  # ghosts came back, again and again
    # The upkeep after a decision runs when a whole upkeep_s has passed since the
    # episode's first one: only then do vehicles come back.
    phases = [((t - start) / upkeep_s) % 1.0 for t in times]
    assert all(min(p, 1.0 - p) < 1e-6 for p in phases), list(zip(times, phases, strict=True))
    if upkeep_s == 2.0:  # and 2 s is not 4 s: some came back between two 4 s marks
        assert any(abs(((t - start) / 4.0) % 1.0 - 0.5) < 1e-6 for t in times), times
