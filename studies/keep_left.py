"""A one-rule driver for comparison: keep left at the top target speed.

Changes to the lane on its left whenever the env's action mask allows it, else asks
for a higher target speed until the top one, else keeps its lane; SUMO's guard does
the rest. On ``highway3/dense`` the left lane flows while the right one crawls behind
trucks, so this rule is what a learned policy must beat to show it learnt more than
"drive on the left" (``docs/results/dqn-ablation.md``). Used as a ``python:`` agent::

    PYTHONPATH=studies .venv/bin/lanesim batch studies/specs/keep_left.toml --workers 2
"""

from __future__ import annotations

from typing import Any

import numpy as np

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
        for action in (Action.LANE_LEFT, Action.FASTER):
            if mask[action]:
                return int(action)
        return int(Action.IDLE)
