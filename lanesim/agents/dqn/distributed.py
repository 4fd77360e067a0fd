"""Ape-X-style DQN on Ray: many simulation actors feed one learner.

Each actor is a Ray actor process with its own lanesim env (libsumo: one
simulation per process), a copy of the Q-network and its own exploration rate
from the Ape-X ladder εᵢ = ε^(1 + α·i/(N−1)). Actors step ε-greedily with the
same :class:`~lanesim.agents.dqn.train.Collector` as the single-process trainer and send what
they saw — newest frames only, as replay-memory events — to the learner. The
learner is the single-process one (:class:`~lanesim.agents.dqn.train.Learner`, one
:class:`~lanesim.agents.dqn.train.ReplayMemory` with a stream per actor, the same update,
checkpoints, CSV log and learning curve); every ``publish_every_updates``
updates it puts its weights into the Ray object store for the actors' next
round. An actor whose process dies is replaced and its stream simply starts a
new episode; the run goes on and the restarts are logged.

On one machine ``ray.init()`` starts a local Ray; on a cluster pass
``address="auto"`` (or ``ray://host:10001``) after ``ray start --head`` /
``ray start --address ...``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lanesim.agents.dqn.checkpoint import space_signature
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.envs import make_vector_env
from lanesim.agents.dqn.networks import make_network
from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.agents.dqn.stopping import StopRequests, TrainingInterrupted
from lanesim.agents.dqn.train import (
    PHASE_LABELS,
    Collector,
    check_machine,
    finish,
    linear_epsilon,
    make_shield,
    start_run,
)
from lanesim.agents.dqn.training import (
    TrainingLog,
    WriteFailed,
    resolve_config,
    write_config,
)
from lanesim.core.atomic import write_text
from lanesim.core.errors import LanesimError


@dataclass(frozen=True)
class DistributedConfig:
    """How the actors and the learner share the work."""

    actors: int = 2
    """simulation actors (one env each, one process each)"""
    address: str | None = None
    """Ray address: None starts a local Ray, 'auto' or 'ray://host:port' joins a cluster"""
    apex_epsilon: float = 0.4
    """base ε of the Ape-X ladder"""
    apex_alpha: float = 7.0
    """exponent spread of the Ape-X ladder"""
    collect_steps: int = 50
    """env steps an actor takes per round before sending its transitions"""
    publish_every_updates: int = 50
    """learner updates between weight broadcasts to the actors"""


def actor_epsilon(index: int, actors: int, base: float, alpha: float) -> float:
    """The Ape-X ladder: εᵢ = base^(1 + alpha·i/(N−1)); one actor gets ``base``."""
    if actors <= 1:
        return base
    return base ** (1 + alpha * index / (actors - 1))


class EventRecorder:
    """A replay sink that records events (newest frames only) for the learner."""

    def __init__(self) -> None:
        self.events: list[tuple] = []

    @staticmethod
    def _newest(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {k: (v[-1:] if k in ("image", "sensor") else v) for k, v in obs.items()}

    def add_observation(self, stream: int, obs: dict, first: bool) -> None:
        self.events.append(("obs", self._newest(obs), first))

    def add_transition(self, stream: int, action: int, reward: float, terminated: bool,
                       next_obs: dict) -> None:
        self.events.append(("step", action, reward, terminated, self._newest(next_obs)))

    def take(self) -> list[tuple]:
        events, self.events = self.events, []
        return events


def replay_events(memory: ReplayMemory, stream: int, events: list[tuple]) -> int:
    """Write an actor's events into its stream; return the transitions added."""
    added = 0
    for event in events:
        if event[0] == "obs":
            memory.add_observation(stream, event[1], first=event[2])
        else:
            _, action, reward, terminated, next_obs = event
            memory.add_transition(stream, action, reward, terminated, next_obs)
            added += 1
    return added


class SimulationActor:
    """One env, one policy copy, ε-greedy collection (made a Ray actor at run time)."""

    def __init__(self, cfg: dict, index: int, seed: int) -> None:
        import torch

        torch.set_num_threads(1)
        self.cfg = DQNConfig(**cfg)
        self.envs = make_vector_env(self.cfg, 1)
        signature = space_signature(self.envs.single_observation_space)
        self.net = make_network(self.cfg, signature, int(self.envs.single_action_space.n))
        self.net.eval()
        self.recorder = EventRecorder()
        self.collector = Collector(self.envs, self.recorder, np.random.default_rng(seed),
                                   make_shield(self.cfg))
        self.collector.reset([seed])

    def pid(self) -> int:
        return os.getpid()

    def collect(self, steps: int, epsilon: float, weights=None) -> tuple[list, list, float]:
        """Take ``steps`` env steps; return (events, finished episodes' KPIs, steps/s)."""
        if weights is not None:
            self.net.load_state_dict(weights)
        t0 = time.perf_counter()
        finished = []
        for _ in range(steps):
            finished += self.collector.step(self.net, epsilon)
        return self.recorder.take(), finished, steps / (time.perf_counter() - t0)

    def close(self) -> None:
        self.envs.close()


def _ray():
    try:
        import ray
    except ModuleNotFoundError:
        raise LanesimError("--backend ray", "Ray is not installed",
                           "pip install 'lanesim[ray]'") from None
    return ray


def train_distributed(cfg: DQNConfig, dist: DistributedConfig, out: Path, resume: bool = False,
                      init_from: str | None = None, quiet: bool = False, log=print) -> Path:
    """Ape-X-style training on Ray; the same outputs, resume, stop on a signal and
    refusals as :func:`lanesim.agents.dqn.train.train`."""
    from tqdm import tqdm

    if dist.actors < 1:
        raise LanesimError("--actors", f"{dist.actors} actors", "use at least 1")
    cfg = resolve_config(cfg, out, resume, init_from)
    if cfg.mask_loss:  # the actors' events carry no masks
        raise LanesimError("--backend ray", f"cannot train with mask_loss {cfg.mask_loss} "
                           "(the actors send no safety masks)", "train it with --backend local")
    ray = _ray()
    # Actors on a cluster (an address) run on its machines; a local Ray's run on this one.
    check_machine(cfg, 0 if dist.address else dist.actors, dist.actors, resume,
                  where="--actors")
    write_config(cfg, out)
    started_ray = not ray.is_initialized()
    if started_ray:
        # address="local" always starts a private Ray, even if a cluster runs here.
        kwargs = {"address": dist.address} if dist.address else {
            "address": "local", "num_cpus": max(os.cpu_count() or 1, dist.actors)}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
    probe = make_vector_env(cfg, 1)  # the learner's view of the spaces (no SUMO started)
    space, n_actions = probe.single_observation_space, int(probe.single_action_space.n)
    probe.close()
    remote_actor = ray.remote(num_cpus=1)(SimulationActor)
    run = None
    stopping = contextlib.ExitStack()
    try:
        run = start_run(cfg, out, space, n_actions, resume, init_from, log)
        memory = ReplayMemory(cfg.buffer_size, run.signature, dist.actors)
        tlog = TrainingLog(out, resume=resume, resume_step=run.step if resume else None)
        cfg_dict = cfg.__dict__.copy()
        restarts = [0] * dist.actors
        generation = [0] * dist.actors

        def spawn(i: int):
            # A fresh seed per actor and per restart, so a replacement does not replay.
            seed = cfg.seed * 1000 + run.episode + 100 * i + 10_000 * generation[i]
            return remote_actor.remote(cfg_dict, i, seed)

        actors = [spawn(i) for i in range(dist.actors)]
        pids = ray.get([a.pid.remote() for a in actors])
        _write_actors(out, pids, restarts)
        epsilons = [actor_epsilon(i, dist.actors, dist.apex_epsilon, dist.apex_alpha)
                    for i in range(dist.actors)]
        weights = ray.put({k: v.cpu() for k, v in run.learner.online.state_dict().items()})
        published_at = run.learner.updates

        def epsilon_for(i: int) -> float:
            if run.observing:
                return 1.0
            # The single-process schedule while it is above the actor's rung of the
            # Ape-X ladder, then the rung: early on every actor explores as much as
            # one env would; later they span greedy to exploratory.
            return max(epsilons[i], linear_epsilon(cfg, run.step)) if dist.actors > 1 \
                else linear_epsilon(cfg, run.step)

        pending = {actors[i].collect.remote(dist.collect_steps, epsilon_for(i), weights): i
                   for i in range(dist.actors)}
        loss = math.nan
        run.start_clock()
        bar = tqdm(total=cfg.total_steps, initial=run.step, disable=quiet, unit="step",
                   desc=PHASE_LABELS[run.phase])
        next_checkpoint = (run.step // cfg.checkpoint_every + 1) * cfg.checkpoint_every
        stop = stopping.enter_context(StopRequests())
        while run.step < cfg.total_steps and stop.signal is None:
            ready, _ = ray.wait(list(pending), num_returns=1)
            i = pending.pop(ready[0])
            try:
                events, finished, actor_sps = ray.get(ready[0])
            except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError) as err:
                restarts[i] += 1
                generation[i] += 1
                log(f"actor {i} died ({type(err).__name__}); restarting it "
                    f"(restart {restarts[i]})")
                actors[i] = spawn(i)
                pids[i] = ray.get(actors[i].pid.remote())
                _write_actors(out, pids, restarts)
                pending[actors[i].collect.remote(dist.collect_steps, epsilon_for(i),
                                                 weights)] = i
                continue
            new_steps = replay_events(memory, i, events)
            new_loss = run.maybe_update(memory, new_steps)
            loss = loss if new_loss is None else new_loss
            bar.update(new_steps)
            bar.set_description(PHASE_LABELS[run.phase], refresh=False)
            if run.learner.updates - published_at >= dist.publish_every_updates:
                weights = ray.put({k: v.cpu() for k, v in
                                   run.learner.online.state_dict().items()})
                published_at = run.learner.updates
            run.log_episodes(tlog, finished, epsilon_for(i), loss, actor=i,
                             actor_steps_per_s=round(actor_sps, 1), actor_restarts=restarts[i])
            if run.step >= next_checkpoint:
                run.checkpoint(epsilon_for(0))
                next_checkpoint += cfg.checkpoint_every
            pending[actors[i].collect.remote(dist.collect_steps, epsilon_for(i), weights)] = i
        bar.close()
        ckpt = run.checkpoint(epsilon_for(0))
        if stop.signal is not None:
            raise TrainingInterrupted(stop.signal, run.step, cfg.total_steps, ckpt,
                                      tlog.plot())
        ray.get([a.close.remote() for a in actors], timeout=60)
        log(f"actor restarts: {sum(restarts)} ({', '.join(map(str, restarts))})")
    except WriteFailed as err:
        raise err if run is None else run.after_write_failure(err) from None
    finally:
        stopping.close()
        if started_ray:
            ray.shutdown()
    finish(cfg, ckpt, tlog, run, log)
    return ckpt


def _write_actors(out: Path, pids: list[int], restarts: list[int]) -> None:
    """``actors.json``: each actor's process id and restart count (for people and tests)."""
    actors = [{"index": i, "pid": p, "restarts": r}
              for i, (p, r) in enumerate(zip(pids, restarts, strict=True))]
    write_text(out / "actors.json", json.dumps({"actors": actors}))
