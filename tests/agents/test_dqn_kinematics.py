"""The DQN trains on highway-env's kinematics table (an MLP branch), for real."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lanesim.agents.dqn.checkpoint import load_checkpoint
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.networks import make_network
from lanesim.agents.dqn.train import train
from lanesim.env import LanesimEnv
from tests.roads import short_highway3_scenario

pytestmark = pytest.mark.sumo  # every test here runs SUMO


def test_dqn_trains_on_kinematics(tmp_path):
    scenario = short_highway3_scenario(tmp_path, 800, 20, 15)
    cfg = DQNConfig(scenario=scenario, obs="kinematics", total_steps=200, learning_starts=60,
                    buffer_size=1_000, batch_size=8, target_update_steps=50,
                    checkpoint_every=100, test_episodes=0, seed=3)
    ckpt = train(cfg, tmp_path / "run", quiet=True, log=lambda *_: None)
    state = load_checkpoint(ckpt)
    assert state["step"] == 200 and state["updates"] > 0
    signature = state["observation_signature"]
    assert set(signature) == {"kinematics", "ego"}
    assert signature["kinematics"][0] == [15, 7]

    net = make_network(cfg, signature, 5)
    fresh = {k: v.clone() for k, v in net.state_dict().items()}
    net.load_state_dict(state["online"])
    # The kinematics branch learned: its weights moved away from their initial values
    # (same seed ⇒ same initialisation) and the Q values depend on the table.
    assert not torch.equal(net.kinematics_mlp[1].weight, fresh["kinematics_mlp.1.weight"])
    with LanesimEnv(scenario, overrides={"observation": {"image": False, "sensor": False,
                                                         "kinematics": True}}) as env:
        obs, _ = env.reset(seed=9)
    batch = {k: torch.as_tensor(obs[k][None]) for k in signature}
    empty = dict(batch, kinematics=torch.zeros_like(batch["kinematics"]))
    with torch.no_grad():
        assert not np.allclose(net(batch).numpy(), net(empty).numpy())
