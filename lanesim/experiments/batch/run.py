"""Run a resolved batch spec on a backend: resume, retry, record, report.

The driver owns every file of the output folder; workers only return rows.
Before anything is written it checks the agents against each scenario's
observation space and the folder's manifest against the spec. Then it skips
finished (scenario, agent, seed, episode) rows, feeds the rest to the backend
one episode per task, appends each finished row to ``episodes.csv`` at once
(flushed and fsynced), retries a failed episode once and then records it with
``reason=error``, and at the end rebuilds ``summary.csv`` (and ``paired.csv``
when the spec names a baseline) and the plots and closes the manifest.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from lanesim.core.atomic import check_output_folder, make_output_folder
from lanesim.core.errors import LanesimError
from lanesim.env.episode import error_row
from lanesim.experiments.batch import manifest
from lanesim.experiments.batch.spec import BatchSpec, Task
from lanesim.experiments.episode_log import EpisodeLog
from lanesim.experiments.report import EPISODES, PAIRED, PLOTS, SUMMARY, Report, build_report

#: An episode is tried this often before it is recorded as an error.
MAX_ATTEMPTS = 2
BACKENDS = ("local", "ray")
ERRORS_LOG = "errors.log"


@dataclass
class Failure:
    key: tuple[str, str, int, int]
    message: str

    def line(self) -> str:
        scenario, agent, seed, episode = self.key
        return f"{scenario} / {agent} / seed {seed} / episode {episode}: {self.message}"


@dataclass
class BatchResult:
    out: Path
    total: int
    skipped: int
    ran: int
    failures: list[Failure] = field(default_factory=list)
    backend: str = "local"
    workers: int = 0
    #: Seconds from the call until the episodes are done (checks and worker start included).
    wall_s: float = 0.0
    #: Seconds from the first task sent to the last result in.
    run_s: float = 0.0
    #: Per successful task, in arrival order: (driver round trip s, worker s, episode
    #: wall_time_s, arrival s since the first task was sent) — for benchmarks.
    timings: list[tuple[float, float, float, float]] = field(default_factory=list)
    report: Report | None = None


def preflight(spec: BatchSpec) -> None:
    """Make each env the batch needs (SUMO does not start) and each agent for it."""
    from lanesim.agents.registry import make_agent
    from lanesim.env.episode import make_env

    for scenario in spec.scenarios:
        by_env: dict[tuple, list[str]] = {}
        for agent in spec.agents:
            task = Task(scenario.label, scenario.ref, spec.env_overrides(scenario, agent),
                        agent, spec.ego_drivers[agent], 0, 0)
            by_env.setdefault(task.env_key, []).append(agent)
        for agents in by_env.values():
            first = agents[0]
            env = make_env(scenario.ref, ego_driver=spec.ego_drivers[first],
                           overrides=spec.env_overrides(scenario, first))
            try:
                for agent in agents:
                    try:
                        make_agent(agent, env.observation_space)
                    except LanesimError as err:
                        where = str(spec.source) if spec.source else "batch spec"
                        raise LanesimError(where, f"agent '{agent}' on scenario "
                                           f"'{scenario.label}': {err.what}", err.hint) from None
            finally:
                env.close()


def make_backend(name: str, workers: int | None = None, address: str | None = None):
    if name == "local":
        if address:
            raise LanesimError("--address", "only the ray backend joins a cluster",
                               "add --backend ray")
        from lanesim.experiments.batch.local import LocalBackend

        return LocalBackend(workers)
    if name == "ray":
        from lanesim.experiments.batch.ray_backend import RayBackend

        return RayBackend(workers, address)
    raise LanesimError("--backend", f"unknown backend '{name}'", f"use {' or '.join(BACKENDS)}")


def check_folder(spec: BatchSpec, force: bool, purpose: str = "batch") -> dict | None:
    """The folder's manifest, if it may be resumed with ``spec``; else a LanesimError.

    With ``purpose="demo"``, a folder whose manifest says an older demo made it is
    cleared (its own files only) and started over; any other folder is refused
    like ``lanesim batch`` refuses it. Call it holding the folder's lock.
    """
    out = spec.out
    if out.exists() and not out.is_dir():
        raise LanesimError(out, "exists and is not a folder", "choose another --out")
    stored = manifest.read(out) if out.exists() else None
    if stored is None:
        if (out / EPISODES).exists() and not force:
            raise LanesimError(out, "holds an episodes.csv but no manifest.json",
                               "use another --out, or --force to add this batch's rows to it")
        return None
    found = manifest.difference(stored.get("spec"), spec.identity())
    if found and not force:
        if purpose == "demo" and stored.get("purpose") == "demo":
            _clear_demo(out)
            return None
        raise LanesimError(out / manifest.MANIFEST, f"the folder holds another batch ({found})",
                           "use another --out, or --force to run this spec into it")
    return stored


def _clear_demo(folder: Path) -> None:
    """Remove the files an older demo wrote into its folder, nothing else."""
    for name in (EPISODES, SUMMARY, PAIRED, manifest.MANIFEST, ERRORS_LOG, *PLOTS):
        (folder / name).unlink(missing_ok=True)


def run_batch(spec: BatchSpec, backend: str = "local", workers: int | None = None,
              address: str | None = None, force: bool = False, progress: bool = True,
              say: Callable[[str], None] = print, purpose: str = "batch") -> BatchResult:
    """Run (or resume) ``spec``; rows go to ``spec.out/episodes.csv`` as they finish.

    ``purpose`` is recorded in the manifest; ``"demo"`` lets ``lanesim demo``
    start its own folder over when the bundled demo spec changed.
    """
    out = spec.out
    check_output_folder(out)
    preflight(spec)
    make_backend(backend, workers, address)  # a bad option fails before the folder is made
    with contextlib.ExitStack() as held:
        # The folder first, then the lock in it, in every process: two batches started
        # at the same moment cannot both see "no folder yet" and both run.
        held.enter_context(_locked_folder(out))
        _close_dead_run(out)
        stored = check_folder(spec, force, purpose)
        started = time.perf_counter()
        log = EpisodeLog(out / EPISODES)
        if log.repair():
            say(f"dropped a half-written last line of {log.path}")
        tasks = spec.tasks()
        wanted = {t.key for t in tasks}
        finished = log.done_keys(count_errors=False) & wanted
        retry = (log.done_keys() & wanted) - finished
        todo = [t for t in tasks if t.key not in finished]
        if backend == "local" and todo:  # no more processes than episodes to run
            workers = min(workers or os.cpu_count() or 1, len(todo))
        runner = make_backend(backend, workers, address)
        if not todo:  # no workers to start: a finished batch reruns in a blink
            runner = _NoBackend(runner.name)
        with runner:  # started before anything is written: a bad --address writes nothing
            if retry:
                log.drop(retry)  # failed before: they get another chance, no duplicate row
            result = BatchResult(out=out, total=len(tasks), skipped=len(finished), ran=0,
                                 backend=runner.name, workers=runner.workers)
            record = _new_manifest(spec, stored, runner, result, purpose)
            manifest.write(out, record)
            plan = (f"{len(todo)} to run on {runner.name} with {runner.workers} worker"
                    f"{'s' if runner.workers != 1 else ''}") if todo else "0 to run"
            say(f"batch: {len(tasks)} episodes ({len(spec.scenarios)} scenarios × "
                f"{len(spec.agents)} agents × {len(spec.seeds)} seeds × {spec.episodes} "
                f"episode{'s' if spec.episodes > 1 else ''}); {len(finished)} done already, "
                f"{plan} → {out}")
            status = "interrupted"
            try:
                _drive(runner, todo, log, result, progress)
                status = "failed episodes" if result.failures else "complete"
            finally:
                result.wall_s = time.perf_counter() - started
                record["runs"][-1].update({"finished": manifest.now(), "status": status,
                                           "ran": result.ran, "failed": len(result.failures),
                                           "wall_s": round(result.wall_s, 3)})
                record.update({"finished": record["runs"][-1]["finished"], "status": status})
                manifest.write(out, record)
        result.report = build_report(out, baseline=spec.baseline or None)
    return result


@contextlib.contextmanager
def _locked_folder(out: Path) -> Iterator[None]:
    """Make ``out`` if needed and hold its lock. If this run made the folder and fails
    before writing a manifest, it takes the folder away again (it holds only our lock
    file), so a refused start leaves nothing; only the lock holder ever does that."""
    made = not out.exists()
    make_output_folder(out)
    with FolderLock(out):
        try:
            yield
        except BaseException:
            if made and not (out / manifest.MANIFEST).exists():
                (out / FolderLock.NAME).unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    out.rmdir()  # only if empty: someone else's files stay
            raise


def _close_dead_run(out: Path) -> dict | None:
    """The stored manifest, its last run marked 'interrupted' if it still says 'running'.

    Called holding the folder's lock, so a run that says 'running' is one whose
    process died without closing it (SIGKILL, power cut).
    """
    stored = manifest.read(out)
    if stored and stored.get("status") == "running":
        if stored.get("runs"):
            stored["runs"][-1].setdefault("finished", None)
            stored["runs"][-1]["status"] = "interrupted"
        stored["status"] = "interrupted"
        manifest.write(out, stored)
    return stored


class FolderLock:
    """An exclusive ``flock`` on ``OUT/.lanesim-batch.lock``; the kernel drops it if we die."""

    NAME = ".lanesim-batch.lock"

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self._file = None

    def __enter__(self) -> FolderLock:
        self._file = (self.folder / self.NAME).open("a")
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.close()
            raise LanesimError(self.folder, "another lanesim batch is running into this "
                               "folder", "wait for it to finish, or use another --out") from None
        return self

    def __exit__(self, *exc) -> None:
        self._file.close()  # closing releases the lock


class _NoBackend:
    """Stands in for a backend when every episode is already done."""

    workers = 0

    def __init__(self, name: str) -> None:
        self.name = name

    def __enter__(self) -> _NoBackend:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def busy(self) -> int:
        return 0


def _drive(runner, todo: list[Task], log: EpisodeLog, result: BatchResult,
           progress: bool) -> None:
    pending = deque(todo)
    attempts: Counter = Counter()
    sent_at: dict[tuple, float] = {}
    bar = tqdm(total=len(todo), unit="ep", desc="episodes", disable=not progress or not todo,
               dynamic_ncols=True)
    started = time.perf_counter()
    try:
        while pending or runner.busy():
            while pending and runner.free():
                task = pending.popleft()
                sent_at[task.key] = time.perf_counter()
                runner.submit(task)
            for task, outcome in runner.wait():
                round_trip = time.perf_counter() - sent_at.pop(task.key)
                if outcome.ok:
                    log.append(outcome.rows)
                    result.ran += 1
                    result.timings.append((round_trip, outcome.worker_s,
                                           float(outcome.rows[0].get("wall_time_s") or 0.0),
                                           time.perf_counter() - started))
                    bar.update()
                    continue
                attempts[task.key] += 1
                if not outcome.retry:
                    attempts[task.key] = MAX_ATTEMPTS
                _log_error(log.path.parent, task, attempts[task.key], outcome)
                if attempts[task.key] < MAX_ATTEMPTS:
                    pending.appendleft(task)
                    continue
                log.append([error_row(*task.key, outcome.error)])
                result.failures.append(Failure(task.key, outcome.error))
                result.ran += 1
                bar.update()
                bar.set_postfix(failed=len(result.failures))
    finally:
        result.run_s = time.perf_counter() - started
        bar.close()


def _log_error(folder: Path, task: Task, attempt: int, outcome) -> None:
    with (folder / ERRORS_LOG).open("a", encoding="utf-8") as f:
        f.write(f"=== {manifest.now()} {task.label} / {task.agent} / seed {task.seed} / "
                f"episode {task.episode}, attempt {attempt} of {MAX_ATTEMPTS}: "
                f"{outcome.error}\n{outcome.detail}\n")


def _new_manifest(spec: BatchSpec, stored: dict | None, runner, result: BatchResult,
                  purpose: str) -> dict:
    run = {"started": manifest.now(), "finished": None, "status": "running",
           "backend": runner.name, "workers": runner.workers,
           "address": getattr(runner, "address", None), "command": manifest.command_line(),
           "skipped": result.skipped}
    record = {
        "lanesim_batch_manifest": 1,
        "purpose": purpose,
        "spec": spec.identity(),
        "spec_file": str(spec.source.resolve()) if spec.source else None,
        "out": str(spec.out),
        "episodes_total": result.total,
        "created": (stored or {}).get("created") or run["started"],
        "started": run["started"], "finished": None, "status": "running",
        "backend": runner.name,
        "versions": manifest.versions(),
        "git": manifest.git_revision(),
        "runs": [*(stored or {}).get("runs", []), run],
    }
    if stored and stored.get("spec") != record["spec"]:  # --force: keep what it was
        record["replaced_specs"] = [*stored.get("replaced_specs", []), stored.get("spec")]
    return record
