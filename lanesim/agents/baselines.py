"""Baseline drivers: SUMO's own driver, a lane keeper, and random actions.

- ``sumo``: SUMO's Krauss car-following and LC2013 lane-change model drive the
  ego (same vehicle type and max speed as the RL ego) — the baseline a SUMO
  user would pick.
- ``keep_lane``: SUMO's car-following at the highest safe speed, no
  discretionary lane changes (only those its route forces where a lane ends).
- ``random``: a uniformly random choice among the actions possible now
  (``info["action_mask"]``), from its own generator seeded at ``reset``.

:func:`keep_left_actions` is a one-rule driver over any set of allowed actions: left,
else faster, else idle, else slower. On ``highway3/dense`` it drives about as fast as
the bundled ``dqn`` with SUMO's guard, and as ``dqn_safe`` behind the DQN's safety layer
(``docs/results``); the ``keep_left`` teacher of the DQN's mask loss is this rule.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lanesim.env.actions import Action

#: :func:`keep_left_actions`' order of preference.
KEEP_LEFT_ORDER = (Action.LANE_LEFT, Action.FASTER, Action.IDLE, Action.SLOWER)


def keep_left_actions(allowed: np.ndarray) -> np.ndarray:
    """The first of left, faster, idle, slower that ``allowed`` (bool (..., 5)) allows in
    each row (slower where none is); int64 (...,)."""
    order = np.asarray(KEEP_LEFT_ORDER)
    picks = np.asarray(allowed, bool)[..., order]
    return np.where(picks.any(axis=-1), order[picks.argmax(axis=-1)],
                    int(Action.SLOWER)).astype(np.int64)


class SumoDriver:
    name = "sumo"
    ego_driver = "sumo"

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: Any, info: dict | None = None) -> int:
        return int(Action.IDLE)  # ignored: SUMO drives


class KeepLane(SumoDriver):
    name = "keep_lane"
    ego_driver = "sumo_keep_lane"


class RandomPolicy:
    name = "random"
    ego_driver = "agent"

    def __init__(self) -> None:
        self._rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def act(self, obs: Any, info: dict | None = None) -> int:
        mask = (info or {}).get("action_mask")
        choices = np.flatnonzero(mask) if mask is not None else np.arange(len(Action))
        return int(self._rng.choice(choices))
