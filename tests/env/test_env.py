"""The Gymnasium environment against real SUMO."""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lanesim
from lanesim.core.errors import LanesimError
from lanesim.env import LanesimEnv
from lanesim.env.actions import Action
from lanesim.env.rewards import TERMS

pytestmark = pytest.mark.sumo  # every test here runs SUMO

SHORT = {"episode": {"duration_s": 10.0}, "traffic": {"warmup_s": 30.0}}


def short(**sections):
    merged = {k: dict(v) for k, v in SHORT.items()}
    for k, v in sections.items():
        merged.setdefault(k, {}).update(v)
    return merged


@pytest.mark.parametrize("env_id", sorted(lanesim.ENV_IDS))
def test_check_env_on_every_registered_env(env_id):
    with gym.make(env_id, overrides=short()) as env:
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("parts", [
    {"image": True, "sensor": False, "ego": False},
    {"image": False, "sensor": True, "ego": False},
    {"image": True, "sensor": True, "ego": True},
])
def test_check_env_image_only_sensor_only_and_both(parts):
    with LanesimEnv("highway3/dense", overrides=short(observation=parts)) as env:
        check_env(env, skip_render_check=True)
        assert set(env.observation_space.spaces) == {k for k, on in parts.items() if on}


def test_observation_shapes_and_dtypes():
    with LanesimEnv("highway3/light", render_mode="rgb_array", overrides=short()) as env:
        obs, info = env.reset(seed=3)
        assert obs["image"].shape == (4, 80, 80) and obs["image"].dtype == np.uint8
        assert obs["sensor"].shape == (4, 360) and obs["sensor"].dtype == np.float32
        assert obs["ego"].shape == (6,) and obs["ego"].dtype == np.float32
        assert 0.0 <= obs["sensor"].min() and obs["sensor"].max() <= 1.0
        frame = env.render()
        assert frame.shape == (320, 320, 3) and frame.dtype == np.uint8
        assert info["action_mask"].dtype == np.int8 and info["action_mask"][Action.IDLE] == 1


def run(env, seed, policy):
    obs, info = env.reset(seed=seed)
    digest = hashlib.sha256()
    rows = []
    for k in range(1000):
        for key in sorted(obs):
            digest.update(obs[key].tobytes())
        obs, reward, terminated, truncated, info = env.step(policy(k, info))
        if terminated or truncated:
            rows.append({k: v for k, v in info["kpi"].items() if k != "wall_time_s"})
            break
    return digest.hexdigest(), rows


def test_same_seed_same_observations_and_kpis():
    def policy(k, info):
        return [Action.FASTER, Action.LANE_LEFT, Action.IDLE, Action.LANE_RIGHT][k % 4]

    with LanesimEnv("highway3/dense", overrides=short()) as env:
        a = run(env, 11, policy)
        b = run(env, 11, policy)
        c = run(env, 12, policy)
    assert a == b
    assert a[0] != c[0]


def test_impossible_lane_change_is_idle_and_flagged():
    with LanesimEnv("highway3/light", overrides=short(ego={"start_lane": 2})) as env:
        _, info = env.reset(seed=0)
        assert info["lane_index"] == 2 and info["action_mask"][Action.LANE_LEFT] == 0
        _, _, _, _, info = env.step(Action.LANE_LEFT)
        assert info["invalid_action"] and info["lane_index"] == 2
        assert not info["lane_change_started"]
        _, _, _, _, info = env.step(Action.LANE_RIGHT)
        assert info["lane_change_started"] and not info["invalid_action"]
        assert info["action_mask"][Action.LANE_LEFT] == 0  # a change is in progress


def test_an_action_outside_discrete_5_is_refused_and_integer_kinds_are_taken():
    with LanesimEnv("highway3/light", overrides=short()) as env:
        env.reset(seed=0)
        for bad in (5, -1, 1.0, "1", None, np.array([1]), np.array(2.0)):
            with pytest.raises(LanesimError, match=r"is not in Discrete\(5\)"):
                env.step(bad)
        for good in (np.int64(3), np.uint8(4), np.array(1), True):
            _, _, terminated, truncated, info = env.step(good)
            assert not (terminated or truncated) and info["time_s"] > 0


def test_lane_change_takes_visible_time():
    with LanesimEnv("highway3/light", overrides=short(ego={"start_lane": 0})) as env:
        for seed in range(6):  # a seed whose traffic leaves a gap on the left soon
            env.reset(seed=seed)
            for _ in range(4):
                _, _, _, _, info = env.step(Action.LANE_LEFT)
                if info["lane_change_started"]:
                    break
            if info["lane_change_started"]:
                break
        assert info["lane_change_started"]
        offsets, lanes = [], []
        for _ in range(6):
            obs, _, _, _, info = env.step(Action.IDLE)
            offsets.append(env._ego.lateral_offset_m)
            lanes.append(info["lane_index"])
        # 2 s at 0.5 s per decision: the ego is between lanes for several decisions.
        assert sum(abs(o) > 0.1 for o in offsets) >= 2
        assert lanes[-1] == 1


def test_faster_and_slower_move_the_target_speed():
    with LanesimEnv("highway3/light", overrides=short()) as env:
        _, info = env.reset(seed=0)
        start = info["target_speed_mps"]
        _, _, _, _, info = env.step(Action.SLOWER)
        assert info["target_speed_mps"] == pytest.approx(max(start - 2.0, 0.0))
        for _ in range(19):  # the time limit is 20 decisions
            _, _, term, trunc, info = env.step(Action.FASTER)
        assert info["target_speed_mps"] == pytest.approx(36.1)
        assert info["action_mask"][Action.FASTER] == 0


def test_reward_terms_are_reported_and_sum_to_the_reward():
    with LanesimEnv("highway3/light", overrides=short()) as env:
        env.reset(seed=0)
        _, reward, _, _, info = env.step(Action.FASTER)
        assert set(info["reward_terms"]) == set(TERMS)
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert info["reward_terms"]["speed"] > 0 and info["reward_terms"]["lane_centre"] > 0


def test_timeout_truncates_with_a_kpi_row():
    with LanesimEnv("highway3/light", overrides=short()) as env:
        env.reset(seed=0)
        for _ in range(100):
            _, _, terminated, truncated, info = env.step(Action.IDLE)
            if terminated or truncated:
                break
        assert truncated and not terminated
        assert info["reason"] == "timeout"
        assert info["kpi"]["sim_time_s"] == pytest.approx(10.0)
        assert info["kpi"]["steps"] == 20


def test_async_vector_env_with_two_spawned_workers():
    fns = [lambda i=i: LanesimEnv("highway3/light",
                                  overrides=short(observation={"image": False}))
           for i in range(2)]
    envs = gym.vector.AsyncVectorEnv(fns, context="spawn")
    try:
        obs, infos = envs.reset(seed=[1, 2])
        assert obs["sensor"].shape == (2, 4, 360)
        for _ in range(25):  # past the 20-decision time limit: autoreset happens
            obs, rewards, terms, truncs, infos = envs.step(np.array([1, 3]))
        # Each worker's reward is its own env's: the sum of that step's reward terms,
        # and the speed term pays both moving cars.
        terms_now = infos["reward_terms"]
        assert rewards.shape == (2,)
        np.testing.assert_allclose(rewards, sum(terms_now[t] for t in TERMS), rtol=1e-6)
        assert (terms_now["speed"] > 0).all() and not (terms | truncs).any()
    finally:
        # AsyncVectorEnv is not a context manager (gymnasium 1.x).
        envs.close()
