"""``lanesim train``: flags derived from DQNConfig, and an honest observing-only run."""

from __future__ import annotations

import csv
import dataclasses

import pytest

from lanesim.agents.dqn.config import DQNConfig
from lanesim.cli.train import dqn_config_fields
from tests.roads import short_highway3_scenario


def test_every_dqnconfig_field_is_a_flag(run_cli):
    names = [f["name"] for f in dqn_config_fields()]
    assert names == [f.name for f in dataclasses.fields(DQNConfig)]
    defaults = {f["name"]: f["default"] for f in dqn_config_fields()}
    assert defaults == {f.name: f.default for f in dataclasses.fields(DQNConfig)}
    text = " ".join(run_cli("train", "--help").out.split())
    for name in names:
        if name != "scenario":
            assert f"--{name.replace('_', '-')}" in text, name
    assert "--gamma GAMMA discount factor (default: 0.99)" in text
    assert "kinematics" in text  # --obs choices come from lanesim.agents.dqn.config.OBS_KINDS


@pytest.mark.sumo
def test_a_run_that_never_leaves_the_observing_phase_says_so(run_cli, tmp_path):
    scenario = short_highway3_scenario(tmp_path, 800, 20, 10)
    out = tmp_path / "run"
    result = run_cli("--quiet", "train", scenario, "--steps", "60", "--learning-starts", "5000",
                     "--buffer-size", "100", "--batch-size", "8", "--test-episodes", "0",
                     "--gamma", "0.9", "--no-dueling", "--obs", "sensor", "--out", out)
    assert result.status == 0, result.err
    assert "no gradient update will happen: learning starts at 5000" in result.out
    with (out / "training.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and {r["phase"] for r in rows} == {"observe"}
    import json

    config = json.loads((out / "config.json").read_text())
    assert config["gamma"] == 0.9 and config["batch_size"] == 8


@pytest.mark.sumo
def test_egos_trains_one_network_on_a_group_and_evaluates_per_ego(run_cli, tmp_path):
    scenario = short_highway3_scenario(tmp_path, 800, 20, 10)
    out = tmp_path / "group"
    result = run_cli("--quiet", "train", scenario, "--egos", "3", "--steps", "120",
                     "--learning-starts", "60", "--buffer-size", "500", "--batch-size", "8",
                     "--test-episodes", "0", "--obs", "sensor", "--out", out)
    assert result.status == 0, result.err
    import json

    config = json.loads((out / "config.json").read_text())
    assert (config["num_envs"], config["vector_env"], config["placement"]) == (
        3, "egos", "together")
    rows = list(csv.DictReader((out / "training.csv").open()))
    assert rows  # episodes of the group's egos, in the one log
    group = tmp_path / "group4.toml"  # the same road with a group of four
    group.write_text(open(scenario).read() + '[egos]\ncount = 4\nplacement = "together"\n')
    evaluated = tmp_path / "eval"
    result = run_cli("--quiet", "run", group, "--agent", f"dqn:{out / 'checkpoint.pt'}",
                     "--seed", "5", "--out", evaluated)
    assert result.status == 0, result.err
    episodes = list(csv.DictReader((evaluated / "episodes.csv").open()))
    assert [int(r["ego"]) for r in episodes] == [0, 1, 2, 3]


def test_egos_with_a_clashing_option_is_one_line(run_cli, tmp_path):
    result = run_cli("train", "--egos", "3", "--num-envs", "2", "--out", tmp_path / "x")
    assert result.status == 2
    assert result.error_line().startswith(
        "lanesim: error: --egos: means --num-envs 3 --vector-env egos --placement together, "
        "not --num-envs 2")
    assert not (tmp_path / "x").exists()
