"""A lookahead driver for comparison: the lane whose traffic ahead is fastest.

Reads SUMO directly (the env and the agent share the process and its libsumo), so it
sees farther and more exactly than any observation the env gives: for the ego's lane
and each neighbour lane it takes the leaders within ``horizon_m`` and scores the lane
by the speed it would allow (a leader close ahead caps it at that leader's speed, one
far ahead barely). It changes lane when another lane scores ``gain_mps`` better, else
asks for the top target speed; SUMO's guard refuses unsafe changes. It measures how
much speed lane choice can buy on a road, the headroom above ``keep_left``
(``docs/results/dqn-ablation.md``). Used as a ``python:`` agent::

    PYTHONPATH=studies .venv/bin/lanesim batch studies/specs/lookahead.toml --workers 2
"""

from __future__ import annotations

from typing import Any

import libsumo
import numpy as np

from lanesim.env.actions import Action
from lanesim.env.lanesim_env import EGO_ID as EGO


def _lane_speed(top: float, leader: tuple[str, float] | None, horizon_m: float) -> float:
    """The speed a lane allows: the leader's speed, blended to ``top`` as its gap grows."""
    if not leader or leader[0] == "" or leader[1] >= horizon_m:
        return top
    vid, gap = leader
    speed = min(libsumo.vehicle.getSpeed(vid), top)
    return speed + (top - speed) * max(gap, 0.0) / horizon_m


class Lookahead:
    """Fastest lane ahead (SUMO's view), else the top target speed."""

    name = "lookahead"
    ego_driver = "agent"
    horizon_m = 300.0
    gain_mps = 0.5

    def __init__(self, observation_space: Any = None) -> None:
        del observation_space

    def reset(self, seed: int | None = None) -> None:
        del seed

    def act(self, obs: Any, info: dict | None = None) -> int:
        mask = (info or {}).get("action_mask", np.ones(len(Action), np.int8))
        veh = libsumo.vehicle
        top = veh.getMaxSpeed(EGO)
        here = _lane_speed(top, veh.getLeader(EGO, self.horizon_m), self.horizon_m)
        best, choice = here + self.gain_mps, None
        for action, leaders in ((Action.LANE_LEFT, veh.getLeftLeaders),
                                (Action.LANE_RIGHT, veh.getRightLeaders)):
            if not mask[action]:
                continue
            found = leaders(EGO, blockingOnly=False)
            near = min(found, key=lambda lg: lg[1]) if found else None
            score = _lane_speed(top, near, self.horizon_m)
            if action == Action.LANE_LEFT:
                score += 0.01  # ties go left
            if score > best:
                best, choice = score, action
        if choice is not None:
            return int(choice)
        if mask[Action.FASTER]:
            return int(Action.FASTER)
        return int(Action.IDLE)
