"""The local backend: a few spawned worker processes on this machine.

Each worker is a fresh interpreter (``spawn``: no libsumo state is inherited)
running :class:`~lanesim.experiments.batch.worker.EpisodeWorker` in a loop, one task at a
time over its own pipe. Because the driver knows which task each worker holds,
a worker that dies (SUMO segfault, out of memory, ``os._exit``) fails exactly
that task and is replaced, and one whose task runs past its time limit is killed
and replaced the same way. A worker whose driver is killed sees its pipe close
and exits after its current episode; on Linux the kernel also kills it when the
driver dies (``PR_SET_PDEATHSIG``), so a stuck episode cannot outlive the batch.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import time
from multiprocessing.connection import Connection, wait

from lanesim.experiments.batch.spec import Task
from lanesim.experiments.batch.worker import EpisodeWorker, TaskResult, timed_out


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when the driver dies (elsewhere: a no-op)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL)
    except (OSError, AttributeError):
        pass  # no prctl: the closed pipe still ends the worker after its episode
    if os.getppid() == 1:  # the driver died before the request was in place
        os._exit(1)


def _worker_main(conn: Connection) -> None:
    _die_with_parent()
    worker = EpisodeWorker()
    try:
        while True:
            task = conn.recv()
            if task is None:
                break
            conn.send(worker.run(task))
    except (EOFError, OSError, KeyboardInterrupt):
        pass  # the driver went away or was interrupted: stop quietly
    finally:
        worker.close()


class _Slot:
    def __init__(self, context) -> None:
        self.conn, child = context.Pipe(duplex=True)
        self.process = context.Process(target=_worker_main, args=(child,), daemon=True,
                                       name="lanesim-batch-worker")
        self.process.start()
        child.close()
        self.task: Task | None = None
        self.deadline = math.inf


class LocalBackend:
    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self._context = multiprocessing.get_context("spawn")
        self._slots: list[_Slot] = []

    def __enter__(self) -> LocalBackend:
        self._slots = [_Slot(self._context) for _ in range(self.workers)]
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def free(self) -> int:
        return sum(slot.task is None for slot in self._slots)

    def busy(self) -> int:
        return len(self._slots) - self.free()

    def submit(self, task: Task) -> None:
        slot = next(s for s in self._slots if s.task is None)
        slot.task = task
        slot.deadline = time.monotonic() + task.timeout_s
        try:
            slot.conn.send(task)
        except OSError:
            pass  # the worker is dead; wait() sees its sentinel and fails the task

    def wait(self) -> list[tuple[Task, TaskResult]]:
        """Block until at least one task ends; return the ended ones."""
        busy = [s for s in self._slots if s.task is not None]
        first_deadline = min(s.deadline for s in busy)
        timeout = None if math.isinf(first_deadline) else max(0.0, first_deadline
                                                               - time.monotonic())
        ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy],
                         timeout))
        done = []
        now = time.monotonic()
        for slot in busy:
            if slot.conn not in ready and slot.process.sentinel not in ready \
                    and now >= slot.deadline:
                # Stuck (a policy that never returns, SUMO in a loop): only a kill ends it.
                slot.process.kill()
                slot.process.join(5)
                done.append((slot.task, timed_out(slot.task)))
                self._replace(slot)
                slot.task = None
                continue
            result = None
            if slot.conn in ready:
                try:
                    result = slot.conn.recv()
                except (EOFError, OSError):
                    result = None
            if result is None and slot.process.sentinel not in ready and slot.conn not in ready:
                continue
            if result is None:
                slot.process.join(5)
                result = TaskResult(ok=False, error=f"worker process died (exit code "
                                    f"{slot.process.exitcode})")
                self._replace(slot)
            done.append((slot.task, result))
            slot.task = None
        return done

    def _replace(self, slot: _Slot) -> None:
        slot.conn.close()
        fresh = _Slot(self._context)
        slot.conn, slot.process = fresh.conn, fresh.process

    def close(self) -> None:
        for slot in self._slots:
            try:
                if slot.task is None:
                    slot.conn.send(None)
            except OSError:
                pass
        for slot in self._slots:
            slot.process.join(timeout=10 if slot.task is None else 0)
            if slot.process.is_alive():
                slot.process.terminate()
                slot.process.join(timeout=5)
            slot.conn.close()
        self._slots = []
