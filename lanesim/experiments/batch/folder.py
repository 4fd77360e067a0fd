"""An output folder that one lanesim command writes at a time, cleaned of leftovers.

``lanesim batch``, ``run``, ``eval`` and ``demo`` all hold :class:`FolderLock` — an
exclusive ``flock`` on ``OUT/.lanesim-batch.lock`` — while they read what the folder
holds and append to it, so two of them can never both decide an episode is still to
run. :func:`locked_folder` makes the folder first and then takes the lock, in every
process, so simultaneous starts into a new folder cannot both see "no folder yet".
The holder writes its command and process id into the lock file, so a refused second
command can say who holds it. Once the lock is held, :func:`remove_leftovers` removes
the temporary files a killed writer of this folder's outputs left behind
(:func:`~lanesim.core.atomic.remove_stale_parts`: our own names only, never one a
live writer holds).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from lanesim.core.atomic import make_output_folder, remove_stale_parts, write_error
from lanesim.core.errors import LanesimError
from lanesim.experiments.batch import manifest
from lanesim.experiments.report import EPISODES, PAIRED, PLOTS, SUMMARY

#: The files a command writes whole into its folder (their temporary parts are ours).
OUTPUTS = (manifest.MANIFEST, EPISODES, SUMMARY, PAIRED, *PLOTS)


class FolderLock:
    """An exclusive ``flock`` on ``OUT/.lanesim-batch.lock``; the kernel drops it if we die."""

    NAME = ".lanesim-batch.lock"

    def __init__(self, folder: Path, command: str = "batch") -> None:
        self.folder = folder
        self.command = command
        self._file = None

    def __enter__(self) -> FolderLock:
        path = self.folder / self.NAME
        try:
            self._file = path.open("a+")
        except OSError as err:
            raise write_error(path, err) from None
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            command, pid = self._holder()
            self._file.close()
            raise LanesimError(self.folder, f"another lanesim {command} is running into this "
                               f"folder{f' (pid {pid})' if pid else ''}",
                               "wait for it to finish, or use another --out") from None
        self._say(f"{self.command} {os.getpid()}\n")
        return self

    def __exit__(self, *exc) -> None:
        self._say("")
        self._file.close()  # closing releases the lock

    def _say(self, text: str) -> None:
        """Who holds the lock, for a refused second command (a courtesy: never fatal)."""
        with contextlib.suppress(OSError):
            self._file.seek(0)
            self._file.truncate()
            self._file.write(text)
            self._file.flush()

    def _holder(self) -> tuple[str, str]:
        """(command, pid) from the lock file; the holder writes them just after locking."""
        deadline = time.monotonic() + 1.0
        while True:
            with contextlib.suppress(OSError):
                self._file.seek(0)
                command, _, pid = self._file.read(200).strip().partition(" ")
                if command.isidentifier() and pid.isdigit():
                    return command, pid
            if time.monotonic() > deadline:
                return "command", ""
            time.sleep(0.02)


@contextlib.contextmanager
def locked_folder(out: Path, command: str = "batch") -> Iterator[None]:
    """Make ``out`` if needed and hold its lock. If this call made the folder and what
    runs inside fails before a manifest is written, the folder goes again (it holds only
    our lock file), so a refused start leaves nothing; only the lock holder does that."""
    made = not out.exists()
    make_output_folder(out)
    with FolderLock(out, command):
        try:
            yield
        except BaseException:
            if made and not (out / manifest.MANIFEST).exists():
                (out / FolderLock.NAME).unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    out.rmdir()  # only if empty: someone else's files stay
            raise


def remove_leftovers(out: Path, also: Iterable[str] = ()) -> list[Path]:
    """Remove temporary parts killed writers of this folder's outputs left (hold the lock)."""
    return remove_stale_parts(out, [*OUTPUTS, *also])
