"""Writing outputs: the one atomic write, and output folders checked before any work.

A reader (or a run killed half-way) sees either the old file or the new one,
never a part: the content goes to a temporary file with a unique name in the
target's own folder (so two processes never share one, and the rename stays on
one file system), is flushed and fsynced, renamed over the target, and the
folder is fsynced so the rename itself survives a power cut. On any error the
temporary file is removed and the target is left as it was.

:func:`atomic_path` hands out the temporary path for writers that want a file
name (matplotlib, imageio, OpenCV, ``torch.save``); :func:`atomic_open` a file
object; :func:`write_text` and :func:`write_bytes` cover the rest. Files that
grow by appending (``episodes.csv``, ``training.csv``) are not written whole and
do not come here.

:func:`check_output_folder` tells, before a command does any work, whether its
``--out`` folder can be made (it makes nothing), and :func:`make_output_folder`
makes it once the work has produced something to put there; both turn the
file system's refusal into one :class:`~lanesim.core.errors.LanesimError` line.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from lanesim.core.errors import LanesimError


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on a folder; the rename is done anyway
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it becomes ``path``.

    The temporary name keeps ``path``'s suffix, since some writers pick the
    format from it (``.png``, ``.mp4``).
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                                    suffix=f".part{path.suffix}")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # mkstemp makes the file private; the result gets the permissions of any new file.
        os.chmod(tmp, 0o666 & ~_current_umask())
        with tmp.open("rb") as written:
            os.fsync(written.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_folder(path.parent)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO]:
    """``open(path, mode)`` on a temporary file that replaces ``path`` when closed cleanly."""
    if not mode.startswith("w"):
        raise ValueError(f"atomic_open writes whole files, mode {mode!r} is not 'w...'")
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
    with atomic_path(path) as tmp, tmp.open(mode, **kwargs) as f:
        yield f


def write_text(path: str | Path, text: str) -> Path:
    with atomic_open(path, "w") as f:
        f.write(text)
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def check_output_folder(path: str | Path, where: str = "--out") -> Path:
    """Refuse an output folder that is a file or cannot be created; create nothing.

    The nearest folder that exists on the way to ``path`` is probed with a
    temporary sub-folder (made and removed at once): permission bits alone do
    not tell, e.g. for root in ``/proc`` or on a read-only mount.
    """
    path = Path(path)
    anchor = path
    while not anchor.exists() and anchor != anchor.parent:
        if anchor.is_symlink():  # a dangling link: mkdir would fail on it
            break
        anchor = anchor.parent
    if anchor.exists() and not anchor.is_dir():
        what = (f"{path} exists and is not a folder" if anchor == path
                else f"cannot create {path}: {anchor} is a file")
        raise LanesimError(where, what, "choose another --out")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".lanesim-probe-", dir=anchor))
    except OSError as err:
        raise LanesimError(where, f"cannot create {path}: {err.strerror or err}",
                           "choose a folder you can write to") from None
    return path


def make_output_folder(path: str | Path, where: str = "--out") -> Path:
    """Create the output folder (and its parents); a refusal is one LanesimError."""
    path = Path(path)
    check_output_folder(path, where)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LanesimError(where, f"cannot create {path}: {err.strerror or err}",
                           "choose a folder you can write to") from None
    return path
