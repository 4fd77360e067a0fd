"""Deliberately failing user policies for the batch fault tests.

Used as ``python:faulty_agents:RaiseOnSeed`` with this folder on ``PYTHONPATH``
(the batch's spawned workers import it again). Both fail on the episode of seed
:data:`FAILING_SEED`, episode 0, and drive normally otherwise.
"""

from __future__ import annotations

import os

from lanesim.core.seeds import episode_seed
from lanesim.env.actions import Action

FAILING_SEED = 1
MESSAGE = "deliberate failure for the batch tests"


class _Idle:
    ego_driver = "agent"

    def __init__(self, observation_space=None) -> None:
        self.observation_space = observation_space

    def act(self, obs, info=None) -> int:
        return int(Action.IDLE)


class RaiseOnSeed(_Idle):
    def reset(self, seed=None) -> None:
        if seed == episode_seed(FAILING_SEED, 0):
            raise RuntimeError(MESSAGE)


class ExitOnSeed(_Idle):
    """Kills its worker process outright, as a SUMO segfault would."""

    def reset(self, seed=None) -> None:
        if seed == episode_seed(FAILING_SEED, 0):
            os._exit(3)


class NoAct:
    """A factory whose policy cannot drive: rejected before the batch starts."""

    def __init__(self, observation_space=None) -> None:
        pass

    def reset(self, seed=None) -> None:
        pass
