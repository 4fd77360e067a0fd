"""The files a run's rows are read from, fingerprinted, and checked again before each episode.

A batch's (or a ``lanesim run``'s) rows depend on more than its settings: on each
scenario's TOML file (workers read it when they make an env), the network file it
names (SUMO reads it again at every reset) and the checkpoint each ``dqn`` agent
loads. :func:`input_files` names them; :class:`Inputs` records each one's sha256
when a run starts and :meth:`Inputs.check` hashes them again — a file is read
again only when its size, times or inode changed, so a check before every episode
costs a few ``stat`` calls — raising one :class:`LanesimError` for the first that
changed. The record goes into the folder's manifest; a resume compares it with the
files as they are now (:func:`first_change`), so rows of two networks or two models
never end up under one label.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lanesim.core.errors import LanesimError

if TYPE_CHECKING:
    from lanesim.core.scenario import Scenario


@dataclass(frozen=True)
class InputFile:
    #: What the file is to the rows: 'scenario file of highway3/dense', 'network of …',
    #: 'checkpoint of dqn:model.pt'.
    what: str
    path: Path


def scenario_files(label: str, scenario: Scenario) -> list[InputFile]:
    """A loaded scenario's own file (when it came from one) and its network file."""
    files = [InputFile(f"scenario file of {label}", Path(scenario.source).resolve())
             ] if scenario.source is not None else []
    return [*files, InputFile(f"network of {label}", Path(scenario.network_file).resolve())]


def checkpoint_file(agent: str) -> InputFile | None:
    """The checkpoint a ``dqn``, ``dqn_safe`` or ``dqn:PATH`` agent loads, else None."""
    from lanesim.agents.registry import CHECKPOINT_AGENTS, parse_spec

    name, arg = parse_spec(agent)
    if name not in CHECKPOINT_AGENTS:
        return None
    from lanesim.agents.dqn.checkpoint import BUNDLED, CHECKPOINT_NAME

    path = Path(arg) if arg else BUNDLED[name]
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    return InputFile(f"checkpoint of {agent}", path.resolve())


def input_files(scenarios: Iterable[tuple[str, str, dict]],
                agents: Iterable[str]) -> list[InputFile]:
    """Every file the rows of these (label, scenario ref, overrides) × agents read."""
    from lanesim.core.scenario import load_scenario

    files = [f for label, ref, overrides in scenarios
             for f in scenario_files(label, load_scenario(ref, overrides or None))]
    files += [f for f in map(checkpoint_file, agents) if f is not None]
    return files


def _stat_key(path: Path) -> tuple | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


class Inputs:
    """The input files of a run, their sha256 as the run started, and the check."""

    def __init__(self, files: Iterable[InputFile]) -> None:
        self.files = list(files)
        self._known: dict[Path, tuple[tuple, str]] = {}
        self.recorded = self.hashes()

    def _sha(self, path: Path) -> str | None:
        key = _stat_key(path)
        if key is None:
            return None
        known = self._known.get(path)
        if known and known[0] == key:
            return known[1]
        from lanesim.sim.roads import sha256_file

        try:
            sha = sha256_file(path)
        except OSError:
            return None
        # Only a file that did not move while it was read is remembered by its stat.
        if _stat_key(path) == key:
            self._known[path] = (key, sha)
        return sha

    def hashes(self) -> dict[str, dict[str, Any]]:
        """``{what: {"path": ..., "sha256": ...}}`` of the files as they are now
        (``sha256`` None for a file that is gone)."""
        return {f.what: {"path": str(f.path), "sha256": self._sha(f.path)} for f in self.files}

    def check(self, during: str, hint: str) -> None:
        """Raise a LanesimError if a file changed since the record: 'changed while
        ``during`` ran'."""
        change = first_change(self.recorded, self.hashes())
        if change:
            path, what = change
            raise LanesimError(path, f"{what} while {during} ran", hint)


def first_change(stored: dict[str, Any] | None,
                 now: dict[str, Any]) -> tuple[str, str] | None:
    """(path, 'what changed') for the first input of ``stored`` that differs in ``now``,
    else None. Inputs ``stored`` does not name (a manifest of an older lanesim) are
    not compared."""
    for what, was in (stored or {}).items():
        current = now.get(what)
        if current is None or not isinstance(was, dict):
            continue
        if was.get("sha256") == current["sha256"]:
            continue
        path = current["path"]
        if current["sha256"] is None:
            return path, f"the {what} is gone (sha256 {_short(was.get('sha256'))} before)"
        moved = "" if was.get("path") in (None, path) else f", was {was.get('path')}"
        return path, (f"the {what} changed (sha256 {_short(was.get('sha256'))} before, "
                      f"{_short(current['sha256'])} now{moved})")
    return None


def _short(sha: str | None) -> str:
    return f"{sha[:12]}…" if sha else "none"
