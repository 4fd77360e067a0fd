"""The Ray backend: one actor per worker, each owning one env, on a Ray cluster.

With no address a fresh local Ray is started (``ray.init(address="local")``,
even if this machine runs a cluster); ``address="auto"`` joins the cluster this
machine belongs to (``ray start --head`` / ``ray start --address ...``) and
``ray://host:10001`` connects through Ray Client. Each
actor holds an :class:`~lanesim.experiments.batch.worker.EpisodeWorker` (one SUMO per actor
process) and runs one task at a time, so results are the same rows as the local
backend's. An actor that dies fails its task and is replaced; one whose task
runs past its time limit is killed and replaced the same way. Nodes need
lanesim installed (the same version), and a user's scenario files or policy
modules must be reachable there (shared folder or a Ray ``runtime_env``).
"""

from __future__ import annotations

import math
import sys
import time

from lanesim.core.errors import LanesimError
from lanesim.experiments.batch.spec import Task
from lanesim.experiments.batch.worker import EpisodeWorker, TaskResult, timed_out


class RayBackend:
    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        try:
            import ray
        except ModuleNotFoundError:
            raise LanesimError("--backend ray", "Ray is not installed",
                               "pip install 'lanesim[ray]'") from None
        self._ray = ray
        self.address = address
        self.requested_workers = workers
        self.workers = workers or 0
        self._started_ray = False
        self._actors: list = []
        self._in_flight: dict = {}  # object ref → (actor index, task, deadline)
        self._idle: list[int] = []

    def __enter__(self) -> RayBackend:
        ray = self._ray
        if not ray.is_initialized():
            # "local": always a fresh Ray of our own, never a cluster found on this machine.
            kwargs = {"address": "local", "include_dashboard": False}
            if self.address:
                kwargs = {"address": self.address}
            elif self.requested_workers:
                kwargs["num_cpus"] = self.requested_workers
            try:
                ray.init(**kwargs)
            except ConnectionError as err:
                raise LanesimError(f"--address {self.address}", f"cannot reach Ray: {err}",
                                   "start the cluster with 'ray start --head', or drop "
                                   "--address for a local Ray") from None
            self._started_ray = True
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        if self.workers > cpus:
            # An actor holds its CPU for good: one beyond the cluster's would never start.
            sys.stderr.write(f"lanesim: the Ray cluster has {cpus} CPUs; using {cpus} "
                             f"workers, not {self.workers}\n")
        self.workers = min(self.workers, cpus) if self.workers else cpus
        self._actor_class = ray.remote(num_cpus=1, max_restarts=0)(EpisodeWorker)
        self._actors = [self._actor_class.remote() for _ in range(self.workers)]
        self._idle = list(range(self.workers))
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def free(self) -> int:
        return len(self._idle)

    def busy(self) -> int:
        return len(self._in_flight)

    def submit(self, task: Task) -> None:
        index = self._idle.pop()
        # An actor runs one task at a time, so its task starts about when it is sent.
        self._in_flight[self._actors[index].run.remote(task)] = (
            index, task, time.monotonic() + task.timeout_s)

    def wait(self) -> list[tuple[Task, TaskResult]]:
        ray = self._ray
        first_deadline = min(deadline for _, _, deadline in self._in_flight.values())
        timeout = None if math.isinf(first_deadline) else max(0.0, first_deadline
                                                               - time.monotonic())
        ready, _ = ray.wait(list(self._in_flight), num_returns=1, timeout=timeout)
        done = []
        if not ready:
            now = time.monotonic()
            for ref, (index, task, deadline) in list(self._in_flight.items()):
                if now >= deadline:  # stuck: only killing its actor ends it
                    del self._in_flight[ref]
                    ray.kill(self._actors[index], no_restart=True)
                    self._actors[index] = self._actor_class.remote()
                    self._idle.append(index)
                    done.append((task, timed_out(task)))
            return done
        for ref in ready:
            index, task, _ = self._in_flight.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayActorError as err:
                result = TaskResult(ok=False, error=f"Ray actor died: {_first_line(err)}")
                self._actors[index] = self._actor_class.remote()
            except ray.exceptions.RayError as err:
                result = TaskResult(ok=False, error=f"Ray failed the task: {_first_line(err)}")
            self._idle.append(index)
            done.append((task, result))
        return done

    def close(self) -> None:
        try:  # let each actor close its env (SUMO, temporary route files) first
            self._ray.get([a.close.remote() for a in self._actors], timeout=10)
        except Exception:  # a dead or stuck actor is killed below anyway
            pass
        for actor in self._actors:
            try:
                self._ray.kill(actor)
            except Exception:  # already gone
                pass
        self._actors, self._in_flight, self._idle = [], {}, []
        if self._started_ray:
            self._ray.shutdown()
            self._started_ray = False


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__
