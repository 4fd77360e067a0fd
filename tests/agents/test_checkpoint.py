"""Checkpoints are data: a crafted pickle runs nothing, old checkpoints keep their network."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
import torch

from lanesim.agents.dqn.checkpoint import (
    BUNDLED_CHECKPOINT,
    FORMAT,
    load_checkpoint,
    save_checkpoint,
)
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.envs import scenario_overrides
from lanesim.agents.dqn.learner import Learner
from lanesim.agents.dqn.policy import load_policy
from lanesim.cli import main
from lanesim.core.errors import LanesimError
from lanesim.env import LanesimEnv
from tests.roads import short_highway3_scenario


class WritesMarker:
    """Unpickling this (outside weights_only) creates the file ``marker``."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory):
    return short_highway3_scenario(tmp_path_factory.mktemp("scen"), 800, 20, 15)


def evil_checkpoint(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "config": WritesMarker(str(marker))}, path)
    return path, marker


def test_the_crafted_pickle_really_runs_code_when_unpickled(tmp_path):
    # The payload is live: an ordinary unpickler creates the marker.
    marker = tmp_path / "live"
    pickle.loads(pickle.dumps(WritesMarker(str(marker))))
    assert marker.exists()


def test_a_crafted_checkpoint_is_refused_and_runs_nothing(tmp_path):
    path, marker = evil_checkpoint(tmp_path)
    with pytest.raises(LanesimError, match="not a lanesim checkpoint"):
        load_checkpoint(path)
    assert not marker.exists()


def test_eval_with_a_crafted_checkpoint_fails_in_one_line(tmp_path, tiny_scenario, capsys):
    path, marker = evil_checkpoint(tmp_path)
    code = main(["eval", tiny_scenario, "--agent", f"dqn:{path}", "--episodes", "1",
                 "--out", str(tmp_path / "eval")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("lanesim: error: ") and "not a lanesim checkpoint" in err[0]
    assert not marker.exists()


def test_a_checkpoint_without_config_fails_in_one_line(tmp_path, tiny_scenario, capsys):
    path = tmp_path / "noconfig.pt"
    torch.save({"format": FORMAT, "online": {}}, path)
    code = main(["eval", tiny_scenario, "--agent", f"dqn:{path}", "--episodes", "1",
                 "--out", str(tmp_path / "eval")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "checkpoint has no 'config'" in err[0]


def reference_q(state: dict, obs: dict[str, np.ndarray]) -> torch.Tensor:
    """The bundled model's network written out by hand: sensor MLP 1440→256, body, head."""
    w = state["online"]
    sensor = torch.as_tensor(obs["sensor"]).reshape(1, -1)
    h = torch.relu(sensor @ w["sensor_mlp.1.weight"].T + w["sensor_mlp.1.bias"])
    z = torch.cat([h, torch.as_tensor(obs["ego"])[None]], dim=1)
    z = torch.relu(z @ w["body.0.weight"].T + w["body.0.bias"])
    return z @ w["head.weight"].T + w["head.bias"]


def test_bundled_checkpoint_loads_safely_and_keeps_its_network():
    state = load_checkpoint(BUNDLED_CHECKPOINT)  # weights_only=True
    assert "net_version" not in state["config"]  # written before revisions: revision 1
    policy = load_policy(None, None)
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs = {"sensor": rng.random((4, 360), dtype=np.float32),
               "ego": rng.random(6, dtype=np.float32)}
        q = policy.net({k: torch.as_tensor(v[None]) for k, v in obs.items()})
        torch.testing.assert_close(q, reference_q(state, obs))
        assert policy.act(obs, {"action_mask": np.ones(5, bool)}) == int(q.argmax())


@pytest.mark.sumo
def test_bundled_checkpoint_drives_in_a_real_env(tiny_scenario):
    policy = load_policy(None, None)
    cfg = DQNConfig(scenario=tiny_scenario, obs="sensor")
    with LanesimEnv(tiny_scenario, overrides=scenario_overrides(cfg)) as env:
        obs, info = env.reset(seed=5)
        actions = []
        for _ in range(10):
            actions.append(policy.act(obs, info))
            assert info["action_mask"][actions[-1]]
            obs, _, terminated, truncated, info = env.step(actions[-1])
            assert not terminated
    assert set(actions) <= set(range(5))


@pytest.mark.parametrize("net_version", [1, 2])
def test_a_checkpoint_rebuilds_its_own_network_revision(tmp_path, net_version):
    signature = {"image": [[4, 80, 80], "uint8"], "ego": [[6], "float32"]}
    cfg = DQNConfig(obs="image", net_version=net_version)
    learner = Learner(cfg, signature, 5)
    path = save_checkpoint(tmp_path / "c.pt", learner, cfg, signature, 10, 1, 0.5,
                           np.random.default_rng(0), 5)
    if net_version == 1:  # as an older lanesim wrote it: no revision in the config
        state = torch.load(path, weights_only=True)
        del state["config"]["net_version"]
        torch.save(state, path)
    policy = load_policy(str(path), None)
    assert policy.net.conv[0].out_channels == {1: 16, 2: 8}[net_version]
    obs = {"image": np.random.default_rng(1).integers(0, 255, (1, 4, 80, 80), np.uint8),
           "ego": np.zeros((1, 6), np.float32)}
    tensors = {k: torch.as_tensor(v) for k, v in obs.items()}
    with torch.no_grad():
        assert torch.equal(policy.net(tensors), learner.online(tensors))


def test_config_round_trips_as_plain_types(tmp_path):
    cfg = DQNConfig(obs="sensor", seed=4)
    signature = {"sensor": [[4, 360], "float32"], "ego": [[6], "float32"]}
    learner = Learner(cfg, signature, 5)
    save_checkpoint(tmp_path / "c.pt", learner, cfg, signature, 0, 0, 1.0,
                    np.random.default_rng(0), 5)
    state = load_checkpoint(tmp_path / "c.pt")
    assert state["config"] == dataclasses.asdict(cfg)
    assert state["observation_signature"] == signature
