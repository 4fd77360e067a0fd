"""The discrete meta-actions, in highway-env's ``DiscreteMetaAction`` order.

``0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER, 4 SLOWER``. FASTER/SLOWER move
the ego's target speed by the scenario's step within [0, ego max speed]; a lane
change asks SUMO for a manoeuvre to the neighbouring lane that takes
``episode.lane_change_duration_s``. A lane change towards a lane that does not
exist, or while one is in progress, is executed as IDLE and flagged.
"""

from __future__ import annotations

import operator
from enum import IntEnum, StrEnum

import numpy as np


class Action(IntEnum):
    LANE_LEFT = 0
    IDLE = 1
    LANE_RIGHT = 2
    FASTER = 3
    SLOWER = 4


class EgoDriver(StrEnum):
    """Who drives the ego: the agent's actions, or SUMO's own models (the baselines)."""

    AGENT = "agent"
    """The actions drive, with or without SUMO's safety checks (``ego.safety``)."""
    SUMO = "sumo"
    """SUMO's Krauss car-following and LC2013 lane changes; actions are ignored."""
    SUMO_KEEP_LANE = "sumo_keep_lane"
    """SUMO's speed control, only the lane changes the route forces; actions ignored."""

    @property
    def agent_drives(self) -> bool:
        return self is EgoDriver.AGENT

    def control_mode(self, safety: str) -> str:
        """The mode :meth:`lanesim.sim.sumo.Simulation.set_control` takes for this driver."""
        if self is EgoDriver.AGENT:
            return safety
        return "sumo_driver" if self is EgoDriver.SUMO else "sumo_keep_lane"


def parse_action(action) -> Action | None:
    """The action an env step was given (a Python or numpy integer, or a 0-d integer
    array, as ``Discrete(5).contains`` accepts), or None if it is not one of them.

    A few µs cheaper per step than asking the gymnasium space, which converts
    through numpy."""
    try:
        index = operator.index(action)
    except TypeError:
        return None
    return Action(index) if 0 <= index < len(Action) else None


#: Lane-index direction of each lane-change action (SUMO: index 0 is rightmost).
LANE_DIRECTION = {Action.LANE_LEFT: +1, Action.LANE_RIGHT: -1}


def action_mask(lane_index: int, lane_count: int, lane_change_in_progress: bool,
                target_speed_mps: float, max_speed_mps: float) -> np.ndarray:
    """Which actions would do what they say right now (int8, 1 = possible)."""
    mask = np.ones(len(Action), dtype=np.int8)
    free = not lane_change_in_progress
    mask[Action.LANE_LEFT] = free and lane_index + 1 < lane_count
    mask[Action.LANE_RIGHT] = free and lane_index > 0
    mask[Action.FASTER] = target_speed_mps < max_speed_mps - 1e-9
    mask[Action.SLOWER] = target_speed_mps > 1e-9
    return mask
