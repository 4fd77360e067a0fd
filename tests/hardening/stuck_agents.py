"""User policies that hang, for the hang and signal tests (``python:stuck_agents:...``).

Batch workers import this module again, so the tests put this folder on
``PYTHONPATH``. Each policy says it got stuck by creating a file in the folder
named by ``LANESIM_TEST_MARKERS`` (when set), so a test can act at the moment
an episode is stuck instead of after a guessed delay.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from lanesim.core.seeds import episode_seed
from lanesim.env.actions import Action

STUCK_SEED = 1


def _mark(name: str) -> None:
    folder = os.environ.get("LANESIM_TEST_MARKERS")
    if folder:
        (Path(folder) / f"{name}-{os.getpid()}").touch()


class _Policy:
    ego_driver = "agent"

    def __init__(self, observation_space=None) -> None:
        self.seed = None

    def reset(self, seed=None) -> None:
        self.seed = seed

    def act(self, obs, info=None) -> int:
        return int(Action.IDLE)


class SleepOnSeed(_Policy):
    """``act()`` never returns in the episode of seed :data:`STUCK_SEED`."""

    def act(self, obs, info=None) -> int:
        if self.seed == episode_seed(STUCK_SEED, 0):
            _mark("stuck")
            while True:
                time.sleep(60)
        return super().act(obs, info)


class SleepAlways(_Policy):
    """``act()`` never returns."""

    def act(self, obs, info=None) -> int:
        _mark("stuck")
        while True:
            time.sleep(60)


class WaitForRelease(_Policy):
    """``reset()`` blocks until the file ``LANESIM_TEST_RELEASE`` exists."""

    def reset(self, seed=None) -> None:
        _mark("waiting")
        release = Path(os.environ["LANESIM_TEST_RELEASE"])
        while not release.exists():
            time.sleep(0.05)
        super().reset(seed)
