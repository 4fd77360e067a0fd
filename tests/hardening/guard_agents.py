"""User policies for the folder-guard and disk-full tests (``python:guard_agents:...``).

Batch workers import this module again, so the tests put this folder on
``PYTHONPATH``. A policy that waits says so by a file in ``LANESIM_TEST_MARKERS``,
so a test acts at the moment it waits, not after a guessed delay.
"""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

# The same folder is on PYTHONPATH for both: an idle policy and the marker files.
from stuck_agents import _mark, _Policy  # noqa: F401  (re-used by the policies below)

from lanesim.core.seeds import episode_seed

#: The (seed, episode) whose reset waits or fills the disk.
SEED, EPISODE = 1, 0


def _chosen(seed) -> bool:
    wanted = int(os.environ.get("LANESIM_TEST_SEED", SEED))
    return seed == episode_seed(wanted, int(os.environ.get("LANESIM_TEST_EPISODE", EPISODE)))


class PauseOnSeed(_Policy):
    """``reset()`` of the chosen episode waits until the file ``LANESIM_TEST_RELEASE``
    exists; every other episode runs at once."""

    def reset(self, seed=None) -> None:
        if _chosen(seed):
            _mark("paused")
            release = Path(os.environ["LANESIM_TEST_RELEASE"])
            while not release.exists():
                time.sleep(0.05)
        super().reset(seed)


class FillDiskOnSeed(_Policy):
    """``reset()`` of the chosen episode fills the file system of ``LANESIM_TEST_FILL``
    with that file, to the last byte it takes (once: not if the file is there)."""

    def reset(self, seed=None) -> None:
        target = Path(os.environ["LANESIM_TEST_FILL"])
        if _chosen(seed) and not target.exists():
            fill(target)
            _mark("filled")
        super().reset(seed)


def fill(target: Path) -> None:
    """Write ``target`` until its file system refuses even one more byte."""
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        chunk = 1 << 16
        while chunk:
            try:
                os.write(fd, b"\0" * chunk)
            except OSError as err:
                if err.errno != errno.ENOSPC:
                    raise
                chunk //= 2
    finally:
        os.close(fd)
