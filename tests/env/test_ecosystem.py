"""lanesim in the RL ecosystem: several envs in one process, check_env with its
render check, and a real Stable-Baselines3 run with an evaluation env."""

from __future__ import annotations

import runpy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lanesim  # noqa: F401
from lanesim.sim.sumo import SecondSimulationWarning

pytestmark = pytest.mark.sumo  # every test here runs SUMO

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SHORT = {"episode": {"duration_s": 10.0}, "traffic": {"warmup_s": 30.0}}


def test_check_env_with_its_render_check():
    # check_env makes a second env (spec.make(render_mode=...)) while this one is open.
    with gym.make("lanesim/Highway-v0", render_mode="rgb_array", overrides=SHORT) as env:
        check_env(env.unwrapped)
        assert env.unwrapped._sim.backend == "libsumo"


def test_two_envs_in_one_process_and_closing_frees_libsumo():
    first = gym.make("lanesim/Highway-v0", overrides=SHORT)
    first.reset(seed=5)
    with pytest.warns(SecondSimulationWarning):
        second = gym.make("lanesim/Highway-v0", overrides=SHORT)
        second.reset(seed=5)
    try:
        assert first.unwrapped._sim.backend == "libsumo"
        assert second.unwrapped._sim.backend == "traci"
        # Same seed, same traffic: the two backends drive the same episode.
        for _ in range(4):
            a, *_ = first.step(3)
            b, *_ = second.step(3)
        np.testing.assert_array_equal(a["sensor"], b["sensor"])
        first.close()
        third = gym.make("lanesim/Highway-v0", overrides=SHORT)
        third.reset(seed=1)
        assert third.unwrapped._sim.backend == "libsumo"
        third.close()
    finally:
        first.close()
        second.close()


def test_stable_baselines3_dqn_trains_with_an_eval_env_in_the_same_process(tmp_path):
    pytest.importorskip("stable_baselines3", reason="the dev extra brings stable-baselines3")
    sb3_dqn = runpy.run_path(str(EXAMPLES / "sb3_dqn.py"), run_name="sb3_dqn")

    options = sb3_dqn["get_options"]([
        "--steps", "300", "--learning-starts", "100", "--buffer-size", "500",
        "--eval-every", "150", "--eval-episodes", "1", "--episode-s", "10",
        "--out", str(tmp_path)])
    path = sb3_dqn["main"](options)
    assert path.is_file()
    evaluations = np.load(tmp_path / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [150, 300]  # both evaluations ran
    assert np.isfinite(evaluations["results"]).all()

    from stable_baselines3 import DQN

    model = DQN.load(path)
    with gym.make("lanesim/Highway-v0", overrides=SHORT) as env:
        obs, _ = env.reset(seed=2)
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(int(action))
