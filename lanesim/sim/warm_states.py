"""Warmed-up traffic, cached on disk: a reset loads it instead of simulating the warm-up.

Simulating a scenario's warm-up (``traffic.warmup_s`` of background traffic
before the ego enters) is most of a reset's cost. With ``[episode] reset =
"warm_state"`` each scenario keeps a pool of ``episode.warm_states`` saved SUMO
states (``simulation.saveState``), each the warm-up run with its own SUMO seed
(the pool slot). An episode with seed ``s`` starts SUMO with ``--load-state``
of the slot ``s`` hashes to and ``--seed s``: the traffic it starts from is a real
warm-up, and everything after it (arrivals, driver imperfection, the ego's
lane) follows ``s``, so the same seed gives the same episode and another seed
another one. (``simulation.loadState`` into a running simulation was not
repeatable here; starting with ``--load-state`` is.)

States are built on first use, or ahead of time by ``lanesim warm``, and kept
under the user cache folder (``$LANESIM_CACHE``, else
``$XDG_CACHE_HOME/lanesim``, else ``~/.cache/lanesim``). A state's folder is
named by a key over everything that shapes it: SUMO's version, the network's
and the generated route file's bytes, the step length and the warm-up time. A
state is trusted only while its record (written after it, atomically) matches
that key and the state file's sha256; a corrupt, truncated or stale file is
rebuilt, never loaded. A state is also XML that SUMO will read, so before it is
trusted it is read by a parser that refuses DTDs and entities
(:mod:`lanesim.sim.sumo.untrusted_xml`): a slot whose files were tampered with (a
DTD, entities, a foreign schema), are not regular files, or whose record is not
lanesim's JSON is rebuilt with one ``lanesim: warning:`` line on stderr — warm
states are a cache. Only a folder sitting where a slot's file belongs is refused
(one line saying how to clear it): lanesim deletes nothing it did not write.

With a traffic window (``lanesim.sim.window``) a state holds only the vehicles in
and near the window around the ego's start (a ``Trim``): the others are taken
out before the state is saved and kept in its record as ghost rows, so that a
reset loads ~40 vehicles instead of the whole road's (loading costs ~0.2 ms a
vehicle: 27 of a 6 km road's 35 ms, 140 ms on 12 km) and its cost no longer
grows with the road.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import stat
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from lanesim.core.atomic import atomic_path, write_text
from lanesim.core.errors import LanesimError, SumoError, one_line
from lanesim.core.scenario import Scenario
from lanesim.sim.sumo import Simulation, SumoConfig, sumo_version
from lanesim.sim.sumo.untrusted_xml import check_xml_file

#: Bumped when the way states are made changes, so older caches are not reused.
FORMAT = 1
#: A record larger than this is not one lanesim wrote (the ghost rows of a trimmed
#: state on the longest road a network may have are a few MB).
MAX_RECORD_BYTES = 64 * 2**20

ConfigFor = Callable[[int, Path | None], SumoConfig]
"""(SUMO seed, state to load or None) → the SUMO configuration of an episode."""


@dataclass(frozen=True)
class Trim:
    """What a traffic window keeps of a warmed-up state: ``take_out`` removes the
    other vehicles from the running simulation and returns them as ghost rows
    (JSON-ready lists); ``recipe`` is everything that decides which (it becomes
    part of the cache key)."""

    take_out: Callable[[Simulation], list[list]]
    recipe: dict


@dataclass(frozen=True)
class WarmGhosts:
    """The vehicles a trimmed state left out, as they were at ``time_s``."""

    rows: list[list]
    time_s: float


def cache_root() -> Path:
    """The user cache folder lanesim keeps warmed-up states in."""
    if os.environ.get("LANESIM_CACHE"):
        return Path(os.environ["LANESIM_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "lanesim"


def _sha256(path: Path) -> str:
    with _open_regular(path) as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


class _NotRegular(OSError):
    """Something other than a regular file where a file is expected."""


def _open_regular(path: Path):
    """``path`` opened for reading, refusing anything but a regular file (a FIFO put
    there must not hang the read: O_NONBLOCK)."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    handle = os.fdopen(fd, "rb")
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        handle.close()
        raise _NotRegular(f"{path} is not a regular file")
    return handle


@dataclass(frozen=True)
class _Distrust:
    """Why a slot's files are not trusted; ``loud``: say so (tampered or damaged),
    else rebuild quietly (missing, stale, or a build that did not finish)."""

    path: Path | str
    what: str
    loud: bool = True


def _folder_in_the_way(path: Path) -> LanesimError:
    return LanesimError(path, "is a folder where lanesim keeps a warm state, so the slot "
                        "cannot be rebuilt", f"remove it with 'rm -r {shlex.quote(str(path))}', "
                        "or set LANESIM_CACHE to another folder")


def _kind(path: Path) -> str:
    """'missing', 'regular' or 'other' for what ``path`` names (a link is 'other');
    a folder is refused (:func:`_folder_in_the_way`)."""
    try:
        mode = path.lstat().st_mode
    except FileNotFoundError:
        return "missing"
    if stat.S_ISDIR(mode):
        raise _folder_in_the_way(path)
    return "regular" if stat.S_ISREG(mode) else "other"


class WarmStates:
    """The pool of warmed-up states of one scenario (and one generated route file)."""

    def __init__(self, scenario: Scenario, route_file: Path, config_for: ConfigFor,
                 root: Path | None = None, trim: Trim | None = None) -> None:
        self.scenario = scenario
        self.config_for = config_for
        self.trim = trim
        self.pool = scenario.episode.warm_states
        self.recipe = {
            "format": FORMAT, "sumo": sumo_version(),
            "network_sha256": _sha256(scenario.network_file),
            "routes_sha256": _sha256(route_file),
            "step_length_s": scenario.step_length_s,
            "warmup_s": scenario.traffic.warmup_s,
            "lane_change_duration_s": scenario.episode.lane_change_duration_s,
            "time_to_teleport_s": scenario.episode.time_to_teleport_s,
            "sumo_args": list(config_for(0, None).extra_args),
        }
        if trim is not None:  # absent otherwise: whole-road caches keep their key
            self.recipe["trim"] = trim.recipe
        key = hashlib.sha256(json.dumps(self.recipe, sort_keys=True).encode()).hexdigest()[:16]
        slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario.name).strip("_") or "scenario"
        self.folder = (root or cache_root()) / "warm_states" / f"{slug}-{key}"
        # slot → (mtime_ns, size) checked, and the ghosts its record holds
        self._trusted: dict[int, tuple[tuple[int, int], WarmGhosts | None]] = {}

    def slot(self, seed: int) -> int:
        """The pool slot of an episode's seed: seeds are spread by a hash, since
        batches number them in strides (seed × 1000 + episode)."""
        digest = hashlib.blake2b(int(seed).to_bytes(8, "little", signed=True), digest_size=8)
        return int.from_bytes(digest.digest(), "little") % self.pool

    def state_path(self, slot: int) -> Path:
        return self.folder / f"slot{slot:04d}.xml"

    def _record_path(self, slot: int) -> Path:
        return self.folder / f"slot{slot:04d}.json"

    def is_valid(self, slot: int) -> bool:
        """Does slot hold a state made by this recipe, byte for byte as recorded, and
        free of DTDs and entities? (A folder in the slot's place raises LanesimError.)"""
        return self._distrust(slot) is None

    def _distrust(self, slot: int) -> _Distrust | None:
        """None if slot can be handed to SUMO, else why not."""
        state, record = self.state_path(slot), self._record_path(slot)
        kinds = {path: _kind(path) for path in (state, record)}
        for path, kind in kinds.items():
            if kind == "missing":
                return _Distrust(path, "missing", loud=False)
            if kind == "other":
                return _Distrust(path, "is not a regular file")
        info = state.stat()
        seen = (info.st_mtime_ns, info.st_size)
        trusted = self._trusted.get(slot)
        if trusted is not None and trusted[0] == seen:
            return None
        try:
            if record.stat().st_size > MAX_RECORD_BYTES:
                return _Distrust(record, f"is larger than {MAX_RECORD_BYTES:,} bytes, "
                                 "more than any record lanesim writes")
            with _open_regular(record) as handle:
                meta = json.loads(handle.read().decode("utf-8"))
        except _NotRegular:
            return _Distrust(record, "is not a regular file")
        except OSError as err:
            return _Distrust(record, f"cannot be read: {err.strerror or err}")
        except (ValueError, RecursionError) as err:  # not JSON, not UTF-8, nested too deep
            reason = "nested too deep" if isinstance(err, RecursionError) else "not JSON"
            return _Distrust(record, f"is not a warm-state record ({reason})")
        if not isinstance(meta, dict):
            return _Distrust(record, "is not a warm-state record (not a JSON object)")
        try:
            matches = (meta.get("recipe") == self.recipe and meta.get("slot") == slot
                       and meta.get("sha256") == _sha256(state))
        except RecursionError:
            return _Distrust(record, "is not a warm-state record (nested too deep)")
        except OSError as err:
            return _Distrust(state, f"cannot be read: {err.strerror or err}")
        if not matches:
            return _Distrust(state, "does not match its record", loud=False)
        ghosts = _ghosts(meta) if self.trim is not None else None
        if self.trim is not None and ghosts is None:
            return _Distrust(record, "holds ghost rows that are not well formed")
        try:
            check_xml_file(state)  # SUMO reads it next: no DTD, no entities
        except LanesimError as err:
            return _Distrust(err.where, err.what)
        self._trusted[slot] = (seen, ghosts)
        return None

    def _make_sure(self, sim: Simulation, slot: int) -> bool:
        """Build slot unless it is trusted (saying why when it was damaged); True if built."""
        distrust = self._distrust(slot)
        if distrust is None:
            return False
        if distrust.loud:
            sys.stderr.write(f"lanesim: warning: {one_line(distrust.path)}: "
                             f"{one_line(distrust.what)}; rebuilding this warm state "
                             "(a cache)\n")
        self.build(sim, slot)
        return True

    def build(self, sim: Simulation, slot: int) -> Path:
        """Simulate slot's warm-up (SUMO seed = slot) and save it; return the state file."""
        self._trusted.pop(slot, None)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise LanesimError(str(self.folder), f"cannot create the warm-state cache: "
                               f"{err.strerror or err}",
                               "set LANESIM_CACHE to a folder you can write to") from None
        for path in (self.state_path(slot), self._record_path(slot)):
            _kind(path)  # a folder in the way is refused before any work
        sim.start(self.config_for(slot, None))
        sim.advance(round(self.scenario.traffic.warmup_s / self.scenario.step_length_s))
        record: dict = {"recipe": self.recipe, "slot": slot}
        if self.trim is not None:
            record["ghosts"] = self.trim.take_out(sim)
            record["ghosts_time_s"] = sim.time_s
        state = self.state_path(slot)
        with atomic_path(state) as tmp:
            sim.save_state(tmp)
        record["sha256"] = _sha256(state)
        write_text(self._record_path(slot), json.dumps(record))
        return state

    def start(self, sim: Simulation, seed: int) -> WarmGhosts | None:
        """Start ``sim`` for an episode with SUMO seed ``seed`` from its warmed-up
        state; returns the vehicles a trimmed state left out (None without a trim)."""
        slot = self.slot(seed)
        state = self.state_path(slot)
        self._make_sure(sim, slot)
        try:
            sim.start(self.config_for(seed, state))
        except SumoError:
            # A state that matched its record but that SUMO refuses (a SUMO bug or
            # a file changed within the same second): make it again, once.
            self.build(sim, slot)
            sim.start(self.config_for(seed, state))
        if self.trim is None:
            return None
        if not self.is_valid(slot):  # changed under us since: make it again, once
            self.build(sim, slot)
            sim.start(self.config_for(seed, state))
            if not self.is_valid(slot):
                raise LanesimError(str(self.folder), "a warm state's record cannot be read "
                                   "back", "check the cache folder's disk")
        return self._trusted[slot][1]

    def warm(self, sim: Simulation, seeds: list[int] | None = None) -> tuple[int, int]:
        """Make sure the states for ``seeds`` (default: the whole pool) exist.

        Returns (slots needed, slots built now).
        """
        slots = (sorted({self.slot(s) for s in seeds}) if seeds is not None
                 else list(range(self.pool)))
        built = 0
        for slot in slots:
            built += self._make_sure(sim, slot)
        return len(slots), built


def _ghosts(meta: dict) -> WarmGhosts | None:
    """The ghost rows of a trimmed state's record, or None if they are not well formed."""
    rows, time_s = meta.get("ghosts"), meta.get("ghosts_time_s")
    if not isinstance(rows, list) or not isinstance(time_s, int | float):
        return None
    for row in rows:
        if not (isinstance(row, list) and len(row) == 6 and isinstance(row[0], list)
                and row[0] and all(isinstance(e, str) for e in row[0])
                and all(isinstance(x, int | float) for x in row[1:5])
                and isinstance(row[3], int) and isinstance(row[5], str)):
            return None
    return WarmGhosts(rows, float(time_s))
