"""What a training run may ask of this machine: env processes and replay memory.

Two settings multiply what a run takes with a number a user types: ``--num-envs
1000`` started a thousand env worker processes of 125-195 MB each, and
``--buffer-size 100000000000`` asked numpy for 33 TiB. Both are checked against the
machine before anything is started or written, and a request past the limit is
refused in one line that gives the limit and its reason:

- **env worker processes** (``vector_env = "processes"``, and the Ray backend's
  actors): at most :data:`WORKERS_PER_CORE` per CPU core this process may use. A
  worker is busy simulating and rendering, so past one per core workers only take
  turns; 4 leaves room for runs whose envs wait on something. And no more than the
  memory available holds at :data:`WORKER_BYTES` each.
- **egos in one SUMO** (``vector_env = "egos"``): one process however many, so cores
  do not bound them; a scenario's ``[egos] count`` bound (:data:`MAX_EGOS`) does, as
  each ego adds to every decision's work, and the road must have room for them
  (the env refuses a road too short).
- **the replay memory**: every array it will hold
  (:meth:`~lanesim.agents.dqn.replay.ReplayMemory.bytes_needed`; numpy reserves them
  at once and they fill as training goes) must fit in :data:`REPLAY_SHARE` of the
  memory available now, less the env workers' share; the rest is the learner's,
  SUMO's and everyone else's.
"""

from __future__ import annotations

import os
from pathlib import Path

from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import MAX_EGOS
from lanesim.core.tables import size_text

#: Env worker processes per usable CPU core.
WORKERS_PER_CORE = 4
#: What one env worker process takes (measured 125-195 MB resident).
WORKER_BYTES = 200 * 2**20
#: The part of the available memory the replay memory may have.
REPLAY_SHARE = 0.75


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity: a container's share)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def available_memory() -> int | None:
    """Bytes this process can still take without swapping, or None if nothing tells:
    the least of the machine's MemAvailable (Linux), its memory cgroup's headroom (a
    container's limit) and its address-space limit (``ulimit -v``)."""
    bounds = [b for b in (_meminfo_available(), _cgroup_headroom(), _address_space_headroom())
              if b is not None]
    return min(bounds) if bounds else None


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _cgroup_headroom() -> int | None:
    """limit − usage of this process's memory cgroup (v2, or v1's memory controller)."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, controllers, path = line.split(":", 2)
        if controllers == "":  # v2
            files = ("memory.max", "memory.current")
            roots = [Path("/sys/fs/cgroup") / path.lstrip("/"), Path("/sys/fs/cgroup")]
        elif "memory" in controllers.split(","):  # v1
            files = ("memory.limit_in_bytes", "memory.usage_in_bytes")
            roots = [Path("/sys/fs/cgroup/memory") / path.lstrip("/"),
                     Path("/sys/fs/cgroup/memory")]
        else:
            continue
        for root in roots:
            try:
                limit, usage = ((root / name).read_text().strip() for name in files)
                if limit != "max" and int(limit) < 2**60:  # v1 says "no limit" with ~2^63
                    return max(0, int(limit) - int(usage))
                break
            except (OSError, ValueError):
                continue
    return None


def _address_space_headroom() -> int | None:
    """What ``ulimit -v`` still leaves this process (its soft limit − its size now)."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft == resource.RLIM_INFINITY:
            return None
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return max(0, soft - int(line.split()[1]) * 1024)
    except (ImportError, OSError, ValueError, IndexError):
        pass
    return None


def worker_limit() -> tuple[int, str]:
    """The most env worker processes this machine runs, and why."""
    cores = usable_cores()
    limit = WORKERS_PER_CORE * cores
    why = (f"{WORKERS_PER_CORE} per CPU core, {cores} core{'s' if cores > 1 else ''} here: "
           f"a worker keeps a core busy and takes ~{size_text(WORKER_BYTES)}")
    memory = available_memory()
    if memory is not None and memory // WORKER_BYTES < limit:
        limit = max(1, memory // WORKER_BYTES)
        why = (f"~{size_text(WORKER_BYTES)} each, {size_text(memory)} of memory available "
               "here")
    return limit, why


def check_env_count(count: int, vector_env: str, where: str = "--num-envs") -> None:
    """Refuse more envs than the machine runs: worker processes ('processes', or Ray
    'actors'), or egos in one SUMO ('egos')."""
    if vector_env == "egos":
        if count > MAX_EGOS:
            raise LanesimError(where, f"{count} egos in one SUMO are more than it hosts: at "
                               f"most {MAX_EGOS} (the bound of a scenario's [egos] count: "
                               "one process steps them all, each adds to every decision)",
                               f"use {where} {MAX_EGOS} or fewer, or --vector-env processes")
        return
    limit, why = worker_limit()
    if count > limit:
        kind = "Ray actor" if where == "--actors" else "env worker"
        raise LanesimError(where, f"{count} {kind} processes are more than this machine "
                           f"runs: at most {limit} ({why})", f"use {where} {limit} or fewer")


def check_replay_memory(capacity: int, signature: dict[str, list], streams: int,
                        workers: int, where: str = "--buffer-size", resumed: bool = False
                        ) -> None:
    """Refuse a replay memory the memory available cannot hold beside ``workers`` env
    worker processes; the message gives the bytes needed and the largest capacity
    that fits (``resumed``: a resumed run keeps its saved capacity)."""
    memory = available_memory()
    if memory is None:
        return
    needed = ReplayMemory.bytes_needed(capacity, signature, streams)
    budget = int(REPLAY_SHARE * memory) - workers * WORKER_BYTES
    if needed <= budget:
        return
    per_transition = needed / max(1, capacity)
    fits = int(max(0, budget) // per_transition)
    workers_text = (f", less ~{size_text(WORKER_BYTES)} for each of {workers} env workers"
                    if workers else "")
    raise LanesimError(where, f"a replay memory of {capacity} transitions needs "
                       f"{size_text(needed)} ({per_transition:.0f} bytes each), more than "
                       f"the {size_text(max(0, budget))} it may have here "
                       f"({REPLAY_SHARE:.0%} of the {size_text(memory)} available"
                       f"{workers_text})",
                       "free some memory: a resumed run keeps its saved buffer_size"
                       if resumed else f"use {where} {fits} or less" if fits
                       else "free some memory")
