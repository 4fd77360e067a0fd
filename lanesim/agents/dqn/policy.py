"""The greedy policy that drives from a DQN checkpoint: ``dqn`` and ``dqn_safe`` (the
bundled models) and ``dqn:PATH`` (any checkpoint ``lanesim train`` wrote), as
``lanesim eval`` and batches run them. A model trained behind its safety layer
drives behind it; ``dqn_nolayer`` (``dqn_safe``'s network) and ``dqn_nolayer:PATH``
drive the same network without the layer, among the actions the env allows: what the
network alone has learned.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from lanesim.agents.dqn.checkpoint import (
    BUNDLED,
    LEGACY_IMAGE_VIEW,
    check_signature,
    checkpoint_config,
    load_checkpoint,
)
from lanesim.agents.dqn.envs import scenario_overrides
from lanesim.agents.dqn.networks import greedy_actions, make_network
from lanesim.agents.shield import SafetyShield, ShieldConfig, shielded


class DQNPolicy:
    """Greedy policy from a checkpoint, for `lanesim eval` and batches."""

    ego_driver = "agent"

    def __init__(self, state: dict, name: str) -> None:
        self.name = name
        self.signature = state["observation_signature"]
        self.n_actions = int(state["n_actions"])
        self.net = make_network(checkpoint_config(state), self.signature, self.n_actions)
        self.net.load_state_dict(state["online"])
        self.net.eval()
        self.shield = None
        if "shield" in state:  # trained behind its safety layer: it drives behind it
            self.shield = SafetyShield(ShieldConfig(**state["shield"]))

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: dict[str, np.ndarray], info: dict | None = None) -> int:
        batch = {k: obs[k][None] for k in self.signature}
        mask = (info or {}).get("action_mask")
        if self.shield is not None:
            allowed = np.ones(self.n_actions, bool) if mask is None else mask
            mask = shielded(allowed, self.shield.mask(obs["sensor"], obs["ego"]))
        return int(greedy_actions(self.net, batch, None if mask is None else mask[None])[0])


def load_policy(checkpoint: str | None, observation_space: gym.spaces.Dict | None,
                bundled: str = "dqn") -> DQNPolicy:
    """Registry factory for ``dqn`` / ``dqn_safe`` (bundled models, ``checkpoint``
    None) and ``dqn:<checkpoint>``."""
    path = Path(checkpoint) if checkpoint else BUNDLED[bundled]
    state = load_checkpoint(path)
    name = f"dqn:{checkpoint}" if checkpoint else bundled
    if observation_space is not None:
        check_signature(state, observation_space, f"agent '{name}'")
    return DQNPolicy(state, name)


def load_safe_policy(checkpoint: None, observation_space: gym.spaces.Dict | None
                     ) -> DQNPolicy:
    """Registry factory for ``dqn_safe``."""
    return load_policy(checkpoint, observation_space, bundled="dqn_safe")


def load_nolayer_policy(checkpoint: str | None, observation_space: gym.spaces.Dict | None
                      ) -> DQNPolicy:
    """Registry factory for ``dqn_nolayer`` (``dqn_safe``'s network) and
    ``dqn_nolayer:<checkpoint>``: the network without its safety layer."""
    policy = load_policy(checkpoint, observation_space, bundled="dqn_nolayer")
    policy.shield = None
    policy.name = f"dqn_nolayer:{checkpoint}" if checkpoint else "dqn_nolayer"
    return policy


def policy_overrides(checkpoint: str | None, bundled: str = "dqn") -> dict:
    """The env settings a checkpoint (or bundled model) was trained with: observation
    parts, and the ground its image covers."""
    state = load_checkpoint(Path(checkpoint) if checkpoint else BUNDLED[bundled])
    observation = scenario_overrides(checkpoint_config(state))["observation"]
    if "image" in state["observation_signature"]:
        observation.update(state.get("image_view", LEGACY_IMAGE_VIEW))
    return {"observation": observation}
