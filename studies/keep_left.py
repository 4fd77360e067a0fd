"""A one-rule driver for comparison: keep left at the top target speed.

Changes to the lane on its left whenever the env's action mask allows it, else asks
for a higher target speed until the top one, else keeps its lane
(:func:`lanesim.agents.baselines.keep_left_actions`); SUMO's guard does the rest.
On ``highway3/dense`` the left lane flows while the right one crawls behind trucks, so
this rule is what a learned policy must beat to show it learnt more than "drive on the
left" (``docs/results/dqn-ablation.md``). :class:`KeepLeftLayer` is the rule among the
actions the DQN's safety layer allows, for SUMO's guard off: the ``keep_left`` teacher
of the DQN's mask loss (``docs/results/dqn-safe-alone.md``). Used as ``python:``
agents::

    PYTHONPATH=studies .venv/bin/lanesim batch studies/specs/keep_left.toml --workers 2
    PYTHONPATH=studies .venv/bin/lanesim batch studies/specs/dqn_safe_taught.toml --workers 2
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lanesim.agents.baselines import keep_left_actions
from lanesim.agents.shield import SafetyShield, shielded
from lanesim.env.actions import Action


class KeepLeft:
    """Left whenever allowed, else faster, else idle."""

    name = "keep_left"
    ego_driver = "agent"

    def __init__(self, observation_space: Any = None) -> None:
        del observation_space  # the rule reads only the action mask

    def reset(self, seed: int | None = None) -> None:
        del seed  # nothing random

    def act(self, obs: Any, info: dict | None = None) -> int:
        mask = (info or {}).get("action_mask", np.ones(len(Action), np.int8))
        return int(keep_left_actions(mask))  # the env always allows IDLE


class KeepLeftLayer(KeepLeft):
    """The same rule among the actions the DQN's safety layer finds safe
    (:mod:`lanesim.agents.shield`, read from the sensor): left, else faster, else
    idle, else slower. For SUMO's guard off (``ego.safety = "none"``), where nothing
    else brakes for the ego."""

    name = "keep_left_layer"

    def __init__(self, observation_space: Any = None) -> None:
        super().__init__(observation_space)
        self.shield = SafetyShield()  # its defaults fit highway3

    def act(self, obs: Any, info: dict | None = None) -> int:
        mask = (info or {}).get("action_mask", np.ones(len(Action), np.int8))
        return int(keep_left_actions(shielded(mask, self.shield.mask(obs["sensor"],
                                                                     obs["ego"]))))
