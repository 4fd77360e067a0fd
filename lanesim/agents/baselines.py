"""Baseline drivers: SUMO's own driver, a lane keeper, and random actions.

- ``sumo``: SUMO's Krauss car-following and LC2013 lane-change model drive the
  ego (same vehicle type and max speed as the RL ego) — the baseline a SUMO
  user would pick.
- ``keep_lane``: SUMO's car-following at the highest safe speed, no
  discretionary lane changes (only those its route forces where a lane ends).
- ``random``: a uniformly random choice among the actions possible now
  (``info["action_mask"]``), from its own generator seeded at ``reset``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lanesim.env.actions import Action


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
