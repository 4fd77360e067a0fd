"""Many egos in one SUMO: PettingZoo's API test, determinism, respawns away from the
others, crashes that end only their own episode, collisions between egos counted for
both, spread egos that never see each other, SB3 on the vector env and through
parameter sharing, and bad [egos] settings as one line."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import lanesim  # noqa: F401  (registers the envs)
from lanesim.core.errors import LanesimError
from lanesim.env.actions import Action
from lanesim.env.multi import ManyEgos
from lanesim.env.parallel import LanesimParallelEnv
from lanesim.env.vector import LanesimVectorEnv, batch_infos
from tests.roads import build_straight_road

pytestmark = pytest.mark.sumo  # every test here runs SUMO

SHORT = {"episode": {"duration_s": 10.0}, "traffic": {"warmup_s": 60.0}}
SENSOR_ONLY = {"observation": {"image": False}}


def short(**sections) -> dict:
    out = {k: dict(v) for k, v in SHORT.items()}
    for key, values in sections.items():
        out.setdefault(key, {}).update(values)
    return out


def centre_distance_m(a, b) -> float:
    (ax, ay), (bx, by) = a.centre_m, b.centre_m
    return math.hypot(ax - bx, ay - by)


def test_the_parallel_env_passes_pettingzoos_api_test():
    env = LanesimParallelEnv("highway3/dense", count=3, overrides=short(**SENSOR_ONLY))
    try:
        parallel_api_test(env, num_cycles=50)
    finally:
        env.close()


def run_rows(seed: int, steps: int = 70) -> list[tuple]:
    """Every ego's KPI rows over ``steps`` decisions of fixed random actions."""
    venv = LanesimVectorEnv(3, "highway3/dense", overrides=short(**SENSOR_ONLY))
    rng = np.random.default_rng(0)
    rows = []
    try:
        venv.reset(seed=seed)
        for _ in range(steps):
            _, _, term, trunc, info = venv.step(rng.integers(0, 5, size=3))
            for i in np.flatnonzero(term | trunc):
                row = {k: v[i] for k, v in info["kpi"].items() if not k.startswith("_")}
                row.pop("wall_time_s")
                rows.append((int(i), tuple(sorted((k, str(v)) for k, v in row.items()))))
    finally:
        venv.close()
    return rows


def test_the_same_seed_gives_the_same_rows_for_every_ego_and_another_seed_others():
    first, again, other = run_rows(4), run_rows(4), run_rows(5)
    assert len(first) >= 6  # 3 egos × 2 episodes of 20 decisions, and respawns
    assert {i for i, _ in first} == {0, 1, 2}
    assert first == again
    assert first != other


def test_a_respawned_ego_appears_away_from_every_ego_and_clear_of_every_vehicle():
    venv = LanesimVectorEnv(4, "highway3/dense", placement="together",
                            overrides=short(**SENSOR_ONLY))
    egos, sensor_m = venv.egos, venv.egos.scenario.observation.sensor_range_m
    rng = np.random.default_rng(1)
    respawns = 0
    try:
        venv.reset(seed=2)
        for _ in range(90):
            _, _, _, _, info = venv.step(rng.integers(0, 5, size=4))
            for i in np.flatnonzero(info.get("_respawned", np.zeros(4, bool))):
                respawns += 1
                me = egos.episodes[f"ego_{i}"]
                for other in egos.ids:
                    if other != f"ego_{i}":
                        assert centre_distance_m(me.ego, egos.episodes[other].ego) > sensor_m
                near, ego = me.snap.neighbours, me.ego
                assert not any(v.startswith("ego_") for v in near.ids)
                for k in range(len(near)):  # no vehicle of its lane overlaps it
                    if near.road_ids[k] == ego.road_id and near.lane_index[k] == ego.lane_index:
                        front, rear = near.lane_pos_m[k], near.lane_pos_m[k] - near.length_m[k]
                        assert rear >= ego.lane_pos_m or front <= ego.lane_pos_m - ego.length_m
                assert me.snap.collisions == []
    finally:
        venv.close()
    assert respawns >= 4


def test_one_egos_crash_ends_only_its_own_episode():
    venv = LanesimVectorEnv(3, "highway3/dense", placement="together",
                            overrides=short(ego={"safety": "none"}, episode={"duration_s": 60.0},
                                            **SENSOR_ONLY))
    try:
        venv.reset(seed=3)
        for _ in range(120):
            actions = np.array([Action.FASTER, Action.IDLE, Action.IDLE])
            _, _, term, trunc, info = venv.step(actions)
            if term[0] and info["reason"][0] == "collision":
                others = [c.other_id for c in venv.egos.episodes["ego_0"].snap.collisions]
                partners = {int(o.split("_")[1]) for o in others if o.startswith("ego_")}
                for i in (1, 2):
                    assert bool(term[i]) == (i in partners)
                return
        pytest.fail("ego_0, flat out without SUMO's guard, never crashed")
    finally:
        venv.close()


def test_together_egos_collide_and_it_counts_for_both(tmp_path):
    net = build_straight_road(tmp_path / "road", lanes=2, length_m=3000.0)
    scenario = tmp_path / "two_lanes.toml"
    scenario.write_text(f'[network]\npath = "{net}"\n[traffic]\ndensity_veh_h_lane = 0\n'
                        'warmup_s = 0\n[ego]\nsafety = "none"\nstart_lane = 0\n'
                        '[egos]\ncount = 2\nplacement = "together"\ngap_m = 40\n'
                        '[observation]\nimage = false\n[episode]\nduration_s = 60\n')
    env = LanesimParallelEnv(str(scenario))
    try:
        env.reset(seed=1)
        egos = env.egos
        behind, ahead = sorted(env.possible_agents, key=lambda a: egos.coords.s(
            egos.episodes[a].ego.road_id, egos.episodes[a].ego.lane_pos_m))
        for _ in range(120):  # the one behind catches up, pulls in, and runs into it
            me, other = egos.episodes[behind].ego, egos.episodes[ahead].ego
            if me.lane_index != other.lane_index and other.lane_pos_m - me.lane_pos_m < 25:
                action = Action.LANE_LEFT if other.lane_index > me.lane_index else \
                    Action.LANE_RIGHT
            else:
                action = Action.FASTER
            _, _, term, _, info = env.step({behind: action, ahead: Action.SLOWER})
            if term.get(behind) or term.get(ahead):
                break
        assert term[behind] and term[ahead]
        assert info[behind]["reason"] == info[ahead]["reason"] == "collision"
        assert info[behind]["kpi"]["collisions"] >= 1 and info[ahead]["kpi"]["collisions"] >= 1
        assert env.agents == []
    finally:
        env.close()


def test_spread_egos_never_see_each_other():
    venv = gym.make_vec("lanesim/Highway-v0", num_envs=3,
                        vectorization_mode="vector_entry_point", overrides=short(**SENSOR_ONLY))
    assert isinstance(venv, LanesimVectorEnv)
    rng = np.random.default_rng(2)
    try:
        venv.reset(seed=6)
        spacing = venv.egos.spacing_m
        assert spacing >= venv.egos.scenario.spread_spacing_m
        s = [venv.egos.coords.s(e.ego.road_id, e.ego.lane_pos_m)
             for e in venv.egos.episodes.values()]
        assert np.diff(sorted(s)).min() > 0.9 * spacing
        for _ in range(100):
            venv.step(rng.integers(0, 5, size=3))
            for episode in venv.egos.episodes.values():
                if episode.snap is not None:
                    assert not any(v.startswith("ego_") for v in episode.snap.neighbours.ids)
    finally:
        venv.close()


def route_positions(egos: ManyEgos) -> np.ndarray:
    """Where SUMO's background vehicles are along the egos' route (NaN: off it)."""
    api = egos._sim.api
    s = [egos.coords.s(api.vehicle.getRoadID(v), api.vehicle.getLanePosition(v))
         for v in api.vehicle.getIDList() if not v.startswith("ego_")]
    return np.array([math.nan if x is None else x for x in s])


def test_spread_egos_each_have_a_window_that_never_overlaps_another():
    venv = LanesimVectorEnv(3, "highway3/dense", overrides=short(**SENSOR_ONLY))
    egos, rng = venv.egos, np.random.default_rng(3)
    window = egos.scenario.window
    try:
        venv.reset(seed=7)
        assert egos.spacing_m >= window.behind_m + window.ahead_m
        upkeeps = 0
        decisions = round(12 * window.upkeep_s / egos.scenario.episode.decision_interval_s)
        for _ in range(decisions):  # 12 upkeeps
            _, _, term, trunc, _ = venv.step(rng.integers(0, 5, size=3))
            if egos.window._last_s != egos._sim.time_s or (term | trunc).any():
                continue  # kept every upkeep_s; a respawn opens a window after the upkeep
            upkeeps += 1
            rears, fronts = egos.window._spans()
            assert len(rears) == 3  # one window per ego, none joined to another
            s = route_positions(egos)
            s = s[~np.isnan(s)]
            out = [x for x in s if not any(r <= x <= f for r, f in zip(
                rears, fronts, strict=True))]
            assert out == []
            assert len(egos.window._ghosts) > len(s) / 2  # the rest of the road goes on
    finally:
        venv.close()
    assert upkeeps >= 10


def test_the_roads_traffic_flows_on_as_long_as_the_vector_env_runs():
    venv = LanesimVectorEnv(1, "highway3/dense", overrides=short(**SENSOR_ONLY))
    egos, sc = venv.egos, venv.egos.sim_scenario
    # A single ego's flows stop this long after time 0, and its road empties within
    # the time a vehicle takes to drive it; the respawning egos' SUMO runs on past both.
    single_end_s = sc.traffic.warmup_s + sc.episode.duration_s + 600.0
    past_s = single_end_s + egos.route_length_m / 15.0
    try:
        venv.reset(seed=5)
        while egos._sim.time_s < past_s:
            venv.step(np.array([int(Action.IDLE)]))
        on_road = egos._sim.api.vehicle.getIDCount() - 1 + len(egos.window._ghosts)
    finally:
        venv.close()
    # highway3/dense holds ~13 vehicles per km and lane: ~230 on its 6 km and 3 lanes
    assert on_road > 150


def test_a_respawned_egos_window_is_filled_from_the_ghosts_at_once():
    egos = ManyEgos("highway3/dense", count=2, placement="spread",
                    overrides=short(**SENSOR_ONLY))
    try:
        egos.reset(seed=8)
        for _ in range(8):
            egos.step({e: int(Action.IDLE) for e in egos.live})
        before = egos.window.inserted
        egos.episodes["ego_1"].done = True
        egos.respawn("ego_1")
        place = egos.places.claims["ego_1"]
        for _ in range(5):  # SUMO may find no room there after all: placed again
            results = egos.step({"ego_0": int(Action.IDLE)})
            if "ego_1" in results:
                break
            place = egos.places.claims["ego_1"]
        centre = egos.coords.s(place.edge_id, place.pos_m)
        assert results["ego_1"][4]["respawned"]
        s = route_positions(egos)
        around = np.sum(np.abs(s - centre) <= 300.0)
        # highway3/dense: ~13 vehicles per km and lane on three lanes
        assert around >= 8
        assert egos.window.inserted > before  # some from the ghosts (some were in its old window)
        other = egos.episodes["ego_0"].ego
        assert abs(egos.coords.s(other.road_id, other.lane_pos_m) - centre) > 900.0
    finally:
        egos.close()


def test_sb3_dqn_trains_on_the_vector_env_and_through_parameter_sharing():
    sb3 = pytest.importorskip("stable_baselines3", reason="the dev extra brings it")
    from lanesim.agents.sb3 import ManyEgoVecEnv, ParameterSharingVecEnv

    for venv in (ManyEgoVecEnv(2, "highway3/dense", overrides=short(**SENSOR_ONLY)),
                 ParameterSharingVecEnv(scenario="highway3/dense", count=2,
                                        overrides=short(**SENSOR_ONLY))):
        try:
            model = sb3.DQN("MultiInputPolicy", venv, learning_starts=50, buffer_size=500,
                            train_freq=4, seed=0, verbose=0)
            model.learn(total_timesteps=200)
            assert model.num_timesteps >= 200
            action, _ = model.predict(venv.reset(), deterministic=True)
            assert action.shape == (2,) and venv.action_space.contains(int(action[0]))
        finally:
            venv.close()


@pytest.mark.parametrize(("egos", "message"), [
    ({"count": 0}, "egos.count = 0 is out of range"),
    ({"placement": "apart"}, "egos.placement = 'apart' is not allowed"),
    ({"count": 16, "placement": "spread"}, "16 spread egos 900 m apart (a traffic window "
                                           "each) need a route of 14,500 m, the route is "
                                           "6,000 m"),
    ({"count": 16, "placement": "spread", "spacing_m": 400},
     "16 spread egos 400 m apart need a route of 6,500 m, the route is 6,000 m"),
])
def test_bad_egos_settings_are_one_line(egos, message):
    with pytest.raises(LanesimError) as err:
        ManyEgos("highway3/dense", overrides={"egos": egos})
    assert message in err.value.line()
    assert "\n" not in err.value.line()


@pytest.mark.parametrize(("egos", "message"), [
    ("count = 0", "egos.count = 0 is out of range (egos.count must be >= 1 and <= 64)"),
    ('placement = "apart"', "egos.placement = 'apart' is not allowed"),
    ('count = 20\nplacement = "spread"', "20 spread egos 400 m apart need a route of 8,100 m"),
])
def test_bad_egos_in_a_scenario_file_are_one_line_and_exit_2(tmp_path, run_cli, egos, message):
    scenario = tmp_path / "egos.toml"
    scenario.write_text(f'[network]\nname = "highway3"\n[egos]\n{egos}\n')
    out = tmp_path / "out"
    result = run_cli("run", str(scenario), "--out", str(out))
    assert result.status == 2
    assert message in result.error_line()
    assert not out.exists()


def test_a_group_episode_writes_one_row_per_ego_with_the_groups_columns(tmp_path, run_cli):
    out = tmp_path / "run"
    result = run_cli("--quiet", "run", "highway3/together4", "--agent", "keep_lane",
                     "--out", str(out))
    assert result.status == 0, result.err
    import pandas as pd

    rows = pd.read_csv(out / "episodes.csv")
    assert list(rows["ego"]) == [0, 1, 2, 3]
    assert (rows["egos"] == 4).all() and rows["reason"].eq("timeout").all()
    group = rows["group_avg_speed_mps"].iloc[0]
    assert group == pytest.approx(rows["avg_speed_mps"].mean())
    assert (rows["group_avg_speed_mps"] == group).all()
    assert rows["min_ego_gap_m"].iloc[0] > 0 and (rows["ego_collisions"] == 0).all()
    report = run_cli("report", str(out))  # the egos' rows share a key but none repeats
    assert report.status == 0 and "warning" not in report.err, report.err


def assert_same_infos(ours: dict, gyms: dict) -> None:
    assert list(ours) == list(gyms)
    for key, value in gyms.items():
        if isinstance(value, dict):
            assert_same_infos(ours[key], value)
            continue
        assert ours[key].dtype == value.dtype and ours[key].shape == value.shape, key
        if value.dtype == object:
            for a, b in zip(ours[key], value, strict=True):
                assert type(a) is type(b) and np.array_equal(np.asarray(a), np.asarray(b)), key
        else:
            np.testing.assert_array_equal(ours[key], value, err_msg=key)


def test_the_vector_envs_infos_are_laid_out_as_gymnasiums_add_info_lays_them():
    venv = LanesimVectorEnv(3, "highway3/dense", overrides=short(**SENSOR_ONLY))
    egos, ids = venv.egos, venv.egos.ids
    rng = np.random.default_rng(1)

    def check(infos: list[dict]) -> None:
        built: dict = {}
        for i, info in enumerate(infos):
            built = venv._add_info(built, info, i)
        assert_same_infos(batch_infos(infos), built)

    try:
        results = egos.reset(seed=4)
        check([results[ego][1] for ego in ids])
        ended = respawned = 0
        for _ in range(50):
            live = egos.live
            results = egos.step({ego: int(rng.integers(0, 5)) for ego in live})
            infos = [results[ego][4] if ego in results else {"respawning": True}
                     for ego in ids]
            check(infos)
            respawned += sum("respawned" in info for info in infos)
            for ego in ids:
                if ego in results and (results[ego][2] or results[ego][3]):
                    ended += 1
                    egos.respawn(ego)
        assert ended >= 3 and respawned >= 3  # ends (KPI rows) and new episodes both met
    finally:
        venv.close()
