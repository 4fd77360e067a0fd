"""A checkpoint records the ground its image covers, which its shape cannot tell (80×80
at any extent), and the env it is evaluated in gets that ground."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lanesim.agents.dqn.checkpoint import LEGACY_IMAGE_VIEW, load_checkpoint, save_checkpoint
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.learner import Learner
from lanesim.agents.dqn.policy import policy_overrides
from lanesim.agents.registry import agent_overrides
from lanesim.core.scenario import load_scenario

IMAGE = {"image": [[4, 80, 80], "uint8"], "ego": [[6], "float32"]}
SENSOR = {"sensor": [[4, 360], "float32"], "ego": [[6], "float32"]}


@pytest.fixture
def narrow_scenario(tmp_path):
    path = tmp_path / "narrow.toml"
    path.write_text('[network]\nname = "highway3"\n[observation]\nimage_across_m = 30\n'
                    'image_along_m = 120\nimage_ahead_fraction = 0.75\n')
    return str(path)


def checkpoint(path, cfg: DQNConfig, signature: dict):
    return save_checkpoint(path, Learner(cfg, signature, 5), cfg, signature, 0, 0, 1.0,
                           np.random.default_rng(0), 5)


def test_the_trained_ground_goes_with_the_checkpoint(tmp_path, narrow_scenario):
    path = checkpoint(tmp_path / "c.pt", DQNConfig(scenario=narrow_scenario, obs="image"),
                      IMAGE)
    view = {"image_across_m": 30.0, "image_along_m": 120.0, "image_ahead_fraction": 0.75}
    assert load_checkpoint(path)["image_view"] == view
    assert policy_overrides(str(path))["observation"].items() >= view.items()
    # Evaluated on the default scenario (100 m × 100 m), the env shows what it learned on.
    evaluated = load_scenario("highway3/dense", agent_overrides(f"dqn:{path}")).observation
    assert evaluated.image_ground_m == (30.0, 120.0) and evaluated.image_ahead_fraction == 0.75


def test_default_ground_is_recorded_resolved(tmp_path):
    path = checkpoint(tmp_path / "c.pt", DQNConfig(obs="image"), IMAGE)
    assert load_checkpoint(path)["image_view"] == {
        "image_across_m": 100.0, "image_along_m": 100.0, "image_ahead_fraction": 0.5}


def test_older_and_image_free_checkpoints(tmp_path, narrow_scenario):
    path = checkpoint(tmp_path / "old.pt", DQNConfig(scenario=narrow_scenario, obs="image"),
                      IMAGE)
    state = torch.load(path, weights_only=True)
    del state["image_view"]  # as written before the extent could be set
    torch.save(state, path)
    assert policy_overrides(str(path))["observation"].items() >= LEGACY_IMAGE_VIEW.items()
    evaluated = load_scenario(narrow_scenario, agent_overrides(f"dqn:{path}")).observation
    assert evaluated.image_ground_m == (100.0, 100.0)  # the full frame's, as it was trained
    sensor = checkpoint(tmp_path / "s.pt", DQNConfig(scenario=narrow_scenario, obs="sensor"),
                        SENSOR)
    assert "image_view" not in load_checkpoint(sensor)
    assert not {"image_across_m", "image_along_m"} & set(
        policy_overrides(str(sensor))["observation"])
