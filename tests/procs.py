"""Processes under /proc, for tests that check what a command leaves running."""

from __future__ import annotations

from pathlib import Path


def _processes():
    """(pid, the fields of /proc/PID/stat after the command) of every process."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        yield int(stat.parent.name), fields


def children(pid: int) -> list[int]:
    """The direct children of ``pid``."""
    return [p for p, fields in _processes() if int(fields[1]) == pid]


def group_alive(pgid: int) -> list[int]:
    """Processes of process group ``pgid`` still running (zombies aside)."""
    return [p for p, fields in _processes() if int(fields[2]) == pgid and fields[0] != "Z"]


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``: children, their children, ..."""
    by_parent: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        by_parent.setdefault(ppid, []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        for child in by_parent.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def alive(pid: int) -> bool:
    """Is ``pid`` running (a zombie is not)?"""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
