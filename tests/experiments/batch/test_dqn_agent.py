"""A ``dqn:<checkpoint>`` agent goes through the batch like any other.

A tiny sensor-only checkpoint is trained here; the batch applies the
observation it was trained on (the registry's agent overrides) on top of the
spec's, which turn the sensor off.
"""

from __future__ import annotations

import json

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec

pytestmark = pytest.mark.sumo  # every test here runs SUMO

pytest.importorskip("torch")


def test_dqn_checkpoint_in_a_batch(tmp_path, run_cli):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text('[network]\nname = "highway3"\n[traffic]\nwarmup_s = 10\n'
                        '[episode]\nduration_s = 10\n')
    trained = run_cli("--quiet", "train", scenario, "--obs", "sensor", "--arch", "compact",
                      "--steps", "40", "--learning-starts", "20", "--buffer-size", "100",
                      "--checkpoint-every", "40", "--test-episodes", "0",
                      "--out", tmp_path / "dqn")
    assert trained.status == 0, trained.err
    agent = f"dqn:{tmp_path / 'dqn' / 'checkpoint.pt'}"
    spec = write_spec(tmp_path / "s.toml", scenarios=["highway3/dense"],
                      agents=["keep_lane", agent], seeds=[0, 1])
    out = tmp_path / "out"
    result = run_cli("--quiet", "batch", spec, "--workers", "2", "--out", out)
    assert result.status == 0, result.err
    rows = read_rows(out)
    assert keys_of(rows) == sorted(("highway3/dense", a, s, 0) for a in ("keep_lane", agent)
                                   for s in (0, 1))
    assert (rows["reason"] != "error").all()
    record = json.loads((out / "manifest.json").read_text())
    assert record["spec"]["agent_overrides"][agent]["observation"]["sensor"] is True
    # A checkpoint that is not there is a one-line error before anything is written.
    missing = write_spec(tmp_path / "m.toml", scenarios=["highway3/dense"],
                         agents=[f"dqn:{tmp_path / 'nope.pt'}"], seeds=[0])
    result = run_cli("batch", missing, "--out", tmp_path / "out2")
    assert result.status == 2 and "agents[0]" in result.error_line()
    assert not (tmp_path / "out2").exists()


def test_the_bundled_safe_model_drives_behind_its_layer_without_sumos_guard(run_cli, tmp_path):
    """``dqn_safe`` by name: the sensor observation it was trained on, its safety
    layer from the checkpoint, and SUMO's guard off as the scenario says."""
    from lanesim.agents.dqn.checkpoint import SAFE_CHECKPOINT, load_checkpoint
    from lanesim.agents.registry import agent_overrides, make_agent

    state = load_checkpoint(SAFE_CHECKPOINT)
    assert state["config"]["safety"] == "none" and state["config"]["shield"] is True
    assert agent_overrides("dqn_safe")["observation"]["sensor"] is True
    out = tmp_path / "out"
    result = run_cli("--quiet", "eval", "highway3/dense", "--agent", "dqn_safe", "--safety",
                     "none", "--episodes", "1", "--seed", "100", "--out", out)
    assert result.status == 0, result.err
    rows = read_rows(out)
    assert rows["agent"].tolist() == ["dqn_safe"] and rows["safety"].tolist() == ["none"]
    assert rows["reason"].tolist() != ["error"]
    policy = make_agent("dqn_safe", None)
    assert policy.name == "dqn_safe" and policy.shield is not None
