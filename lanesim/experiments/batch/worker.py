"""The worker side of a batch: run one episode task in this process, keep the env.

libsumo runs one simulation per process, so a worker owns at most one env (a
``LanesimEnv``, or a ``ManyEgos`` group for ``[egos] count`` > 1): it is kept across
tasks with the same (scenario, overrides, ego driver) — a reset reloads SUMO in
milliseconds — and closed before another is made. Policies are kept per agent spec
alongside it (a checkpoint loads once). An episode that raises becomes a failed
:class:`TaskResult` carrying the message and traceback; the env is thrown away, so a
retry starts clean. Both the local backend's processes and the Ray backend's actors
use this class.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass
from typing import Any

from lanesim.experiments.batch.spec import Task


@dataclass
class TaskResult:
    ok: bool
    #: The episode's KPI rows: one, or one per ego of a group.
    rows: list[dict[str, Any]] | None = None
    error: str = ""
    detail: str = ""
    #: Seconds the worker spent on the task, env set-up included.
    worker_s: float = 0.0
    #: False for a failure a second try would repeat (an episode past its time limit).
    retry: bool = True
    #: Why it is not tried again, when ``retry`` is False (said in errors.log and at the end).
    no_retry: str = ""


def timed_out(task: Task) -> TaskResult:
    """The result of a task whose worker was killed at its time limit (both backends).

    It is not retried: the second try would most likely hang the same way and hold a
    worker for another whole time limit."""
    return TaskResult(ok=False, error=f"timed out after {task.timeout_s:g} s (the episode "
                      f"was killed with its worker)", retry=False, worker_s=task.timeout_s,
                      no_retry="an episode past its time limit is not run again")


class EpisodeWorker:
    def __init__(self) -> None:
        self._env = None
        self._env_key: tuple | None = None
        self._policies: dict[str, Any] = {}

    def run(self, task: Task) -> TaskResult:
        from lanesim.env.episode import run_episodes

        start = time.perf_counter()
        try:
            env = self._env_for(task)
            policy = self._policies.get(task.agent)
            if policy is None:
                from lanesim.agents.registry import make_agent

                policy = self._policies[task.agent] = make_agent(task.agent,
                                                                 env.observation_space)
            rows = run_episodes(env, policy, task.seed, task.episode)
        except Exception as err:  # any failure of one episode is reported, not fatal
            self.close()
            message = f"{type(err).__name__}: {err}"
            return TaskResult(ok=False, error=message, detail=traceback.format_exc(),
                              worker_s=time.perf_counter() - start)
        # The rows are keyed by the spec's names (resume matches them), whatever a
        # policy calls itself.
        for row in rows:
            row["scenario"], row["agent"] = task.label, task.agent
        return TaskResult(ok=True, rows=rows, worker_s=time.perf_counter() - start)

    def _env_for(self, task: Task):
        if self._env is not None and self._env_key == task.env_key:
            return self._env
        self.close()  # only one SUMO per process: the old env goes first
        from lanesim.env.episode import make_env

        self._env = make_env(task.scenario, ego_driver=task.ego_driver,
                             overrides=task.overrides or None)
        self._env_key = task.env_key
        return self._env

    def close(self) -> None:
        env, self._env, self._env_key, self._policies = self._env, None, None, {}
        if env is not None:
            try:
                env.close()
            except Exception:  # closing after a failure must not raise a second error
                pass
