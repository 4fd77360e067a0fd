"""The DQN training loop: Observing → Training → Testing → Finished.

:func:`train` makes the vector env (:mod:`~lanesim.agents.dqn.envs`), and a
:class:`Collector` steps it ε-greedily — with ``shield``, only among the actions the
safety layer of :mod:`lanesim.agents.shield` allows — into the replay memory
(:mod:`~lanesim.agents.dqn.replay`). Observing fills the memory with random
actions; Training anneals ε linearly while the learner
(:mod:`~lanesim.agents.dqn.learner`, inline or in its own thread:
:mod:`~lanesim.agents.dqn.pipeline`) updates; Testing drives greedy episodes on
held-out seeds; a progress bar shows it all. The run's bookkeeping (resume,
``training.csv``, the learning curve) is :mod:`~lanesim.agents.dqn.training`.
"""

from __future__ import annotations

import math
import random
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from lanesim.agents.dqn.checkpoint import CHECKPOINT_NAME, shield_settings, space_signature
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.envs import (
    env_processes,
    learner_threads,
    make_vector_env,
    scenario_overrides,
)
from lanesim.agents.dqn.learner import Learner
from lanesim.agents.dqn.limits import check_env_count, check_replay_memory
from lanesim.agents.dqn.networks import greedy_actions, make_network
from lanesim.agents.dqn.pipeline import Learning, start_learning
from lanesim.agents.dqn.policy import load_policy
from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.agents.dqn.stopping import StopRequests, TrainingInterrupted
from lanesim.agents.dqn.training import (
    Run,
    TrainingLog,
    WriteFailed,
    resolve_config,
    restore,
    write_config,
)
from lanesim.agents.shield import SafetyShield, ShieldConfig, shielded
from lanesim.env.episode import run_episode
from lanesim.env.lanesim_env import LanesimEnv


def linear_epsilon(cfg: DQNConfig, step: int) -> float:
    """ε at ``step``: start → end over epsilon_fraction of training, then flat."""
    span = max(1, int(cfg.epsilon_fraction * cfg.total_steps))
    progress = min(1.0, max(0, step - cfg.learning_starts) / span)
    return cfg.epsilon_start + progress * (cfg.epsilon_end - cfg.epsilon_start)


def make_shield(cfg: DQNConfig) -> SafetyShield | None:
    """The safety layer a run trains behind (``cfg.shield``), set for its scenario."""
    if not cfg.shield:
        return None
    return SafetyShield(ShieldConfig(**shield_settings(cfg)))


def _single(obs: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
    return {key: value[k] for key, value in obs.items()}


class Collector:
    """Steps a vector env ε-greedily and writes what happens into a replay sink.

    The sink has ReplayMemory's ``add_observation`` / ``add_transition``: the
    single-process trainer passes its memory, a distributed actor a recorder
    whose events the learner replays into its memory. Stream ``k`` is env ``k``.
    With ``record_masks`` each observation's mask (the actions the env and the safety
    layer allow) goes to the sink's ``set_mask`` too (``mask_loss`` learns from it).
    """

    def __init__(self, envs: gym.vector.VectorEnv, sink, rng: np.random.Generator,
                 shield: SafetyShield | None = None, record_masks: bool = False) -> None:
        self.envs, self.sink, self.rng = envs, sink, rng
        self.n = envs.num_envs
        self.shield = shield  # explores and acts only among the actions it finds safe
        self.record_masks = record_masks

    def _mask(self, obs: dict[str, np.ndarray], env_mask: np.ndarray) -> np.ndarray:
        if self.shield is None:
            return env_mask
        mask = shielded(env_mask, self.shield.masks(obs["sensor"], obs["ego"]))
        if self.record_masks:  # of the observations just stored, one per stream
            for k in range(self.n):
                self.sink.set_mask(k, mask[k])
        return mask

    def reset(self, seeds: list[int]) -> None:
        self.obs, infos = self.envs.reset(seed=seeds)
        for k in range(self.n):
            self.sink.add_observation(k, _single(self.obs, k), first=True)
        self.mask = self._mask(self.obs, infos["action_mask"])
        self.ended = np.zeros(self.n, bool)

    def step(self, net: nn.Module, epsilon: float, while_stepping=None) -> list[dict]:
        """One step of every env; returns the KPI rows of episodes that ended.

        ``while_stepping()`` runs while env worker processes simulate (the learner's
        updates, so learner and envs use the cores at the same time); with an
        in-process env it runs before the step.
        """
        greedy = (greedy_actions(net, self.obs, self.mask) if epsilon < 1
                  else np.zeros(self.n, np.int64))  # ε = 1: every action is random
        explore = self.rng.random(self.n) < epsilon
        actions = np.array([self.rng.choice(np.flatnonzero(self.mask[k])) if explore[k]
                            else greedy[k] for k in range(self.n)])
        if isinstance(self.envs, gym.vector.AsyncVectorEnv):
            self.envs.step_async(actions)
            if while_stepping is not None:
                while_stepping()
            next_obs, rewards, terminated, truncated, infos = self.envs.step_wait()
        else:
            if while_stepping is not None:
                while_stepping()
            next_obs, rewards, terminated, truncated, infos = self.envs.step(actions)
        for k in range(self.n):
            single = _single(next_obs, k)
            if self.ended[k]:  # NEXT_STEP autoreset: this observation starts an episode
                self.sink.add_observation(k, single, first=True)
            else:
                self.sink.add_transition(k, int(actions[k]), float(rewards[k]),
                                         bool(terminated[k]), single)
        finished = [{"stream": int(k), **{key: infos["kpi"][key][k] for key in infos["kpi"]}}
                    for k in np.flatnonzero(~self.ended & (terminated | truncated))]
        self.ended = terminated | truncated
        self.obs, self.mask = next_obs, self._mask(next_obs, infos["action_mask"])
        return finished


def start_run(cfg: DQNConfig, out: Path, observation_space: gym.spaces.Dict, n_actions: int,
              resume: bool, init_from: str | None, log) -> Run:
    """A new run, a resumed one (everything restored but the replay memory), or one
    whose weights start from another checkpoint (transfer learning)."""
    torch.set_num_threads(learner_threads(cfg))
    signature = space_signature(observation_space)
    random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)  # before the networks are made: their first weights
    run = Run(cfg, Learner(cfg, signature, n_actions), signature, n_actions,
              np.random.default_rng(cfg.seed), observe_until=cfg.learning_starts,
              ckpt_path=out / CHECKPOINT_NAME)
    restore(run, observation_space, resume, init_from, log)
    return run


def check_machine(cfg: DQNConfig, workers: int, streams: int, resumed: bool = False,
                  where: str = "--num-envs") -> None:
    """Refuse a run this machine cannot hold (:mod:`~lanesim.agents.dqn.limits`), before
    an env is started or a file written: ``workers`` env processes (``where`` names
    their count's flag), a replay memory of ``streams`` streams."""
    if cfg.vector_env == "egos":
        check_env_count(cfg.num_envs, "egos", where)
    elif workers:
        check_env_count(workers, "processes", where)
    # One ego's spaces (SUMO does not start): what each stream of the memory stores.
    probe = LanesimEnv(cfg.scenario, overrides={**scenario_overrides(cfg),
                                                "egos": {"count": 1}})
    try:
        signature = space_signature(probe.observation_space)
    finally:
        probe.close()
    check_replay_memory(cfg.buffer_size, signature, streams, workers, resumed=resumed)


#: The progress bar's label of each phase.
PHASE_LABELS = {"observe": "Observing", "refill": "Refilling replay", "train": "Training"}


class ProgressBar:
    """The loop's tqdm bar: the phase, ε as it is now, the last episode's speed."""

    def __init__(self, run: Run, quiet: bool) -> None:
        from tqdm import tqdm

        self.label = PHASE_LABELS[run.phase]
        self.bar = tqdm(total=run.cfg.total_steps, initial=run.step, disable=quiet,
                        unit="step", desc=self.label)
        self.shown: dict[str, str] = {}

    def update(self, run: Run, new_steps: int, epsilon: float, finished: list[dict]) -> None:
        self.bar.update(new_steps)
        if self.label != PHASE_LABELS[run.phase]:
            self.label = PHASE_LABELS[run.phase]
            self.bar.set_description(self.label, refresh=False)
        shown = dict(self.shown, eps=f"{epsilon:.2f}")
        if finished:
            shown["speed_kmh"] = f"{finished[-1]['avg_speed_kmh']:.1f}"
        if shown != self.shown:  # redrawn at tqdm's own pace, not at every step
            self.bar.set_postfix(shown, refresh=False)
            self.shown = shown

    def close(self) -> None:
        self.bar.close()  # tqdm: a second close does nothing


def train(cfg: DQNConfig, out: Path, resume: bool = False, init_from: str | None = None,
          quiet: bool = False, log=print, on_step=None) -> Path:
    """Train (or resume) into ``out``; returns the final checkpoint's path.

    On resume the saved config wins but for ``cfg.total_steps``: the steps to have
    trained in all (:func:`~lanesim.agents.dqn.training.resolve_config`). SIGINT or
    SIGTERM stops the run at the step under way, saves its checkpoint and learning
    curve and raises :class:`~lanesim.agents.dqn.stopping.TrainingInterrupted`; a full
    disk raises one :class:`~lanesim.agents.dqn.training.WriteFailed`, the last
    checkpoint kept whole. ``on_step(run)``, if given, is called after every step of
    the envs (benchmarks).
    """
    cfg = resolve_config(cfg, out, resume, init_from)
    check_machine(cfg, cfg.num_envs if env_processes(cfg) else 0, cfg.num_envs, resume)
    write_config(cfg, out)
    envs = make_vector_env(cfg, cfg.num_envs, processes=env_processes(cfg))
    learning: Learning | None = None
    run: Run | None = None
    bar: ProgressBar | None = None
    try:
        run = start_run(cfg, out, envs.single_observation_space,
                        int(envs.single_action_space.n), resume, init_from, log)
        if resume:
            log(f"resuming {out} at step {run.step}: training on to {cfg.total_steps} steps"
                f" (refilling the replay memory first, to step {run.observe_until})")
        memory = ReplayMemory(cfg.buffer_size, run.signature, cfg.num_envs,
                              masks=run.n_actions if cfg.mask_loss else 0)
        tlog = TrainingLog(out, resume=resume, resume_step=run.step if resume else None)
        log(f"replay memory: {memory.bytes_per_transition():.0f} bytes per transition, "
            f"{memory.bytes_per_transition() * cfg.buffer_size / 2**20:.0f} MiB for "
            f"{cfg.buffer_size} transitions")
        collector = Collector(envs, memory, run.rng, make_shield(cfg),
                              record_masks=bool(cfg.mask_loss))
        collector.reset([cfg.seed * 1000 + run.episode + k for k in range(cfg.num_envs)])
        epsilon = 1.0
        learning = start_learning(run, memory, cfg.num_envs, lambda: make_network(
            cfg, run.signature, run.n_actions))
        run.start_clock()
        bar = ProgressBar(run, quiet)
        with StopRequests() as stop:
            while run.step < cfg.total_steps and stop.signal is None:
                epsilon = 1.0 if run.observing else linear_epsilon(cfg, run.step)
                finished = collector.step(learning.acting_net(), epsilon,
                                          while_stepping=learning.step_done)
                run.log_episodes(tlog, finished, epsilon, learning.loss)
                bar.update(run, cfg.num_envs, epsilon, finished)
                if run.step % cfg.checkpoint_every < cfg.num_envs and stop.signal is None:
                    learning.drain()
                    run.checkpoint(epsilon)
                if on_step is not None:
                    on_step(run)
            bar.close()
            learning.drain()
            ckpt = run.checkpoint(epsilon)
            if stop.signal is not None:
                raise TrainingInterrupted(stop.signal, run.step, cfg.total_steps, ckpt,
                                          tlog.plot())
    except WriteFailed as err:
        raise err if run is None else run.after_write_failure(err) from None
    finally:
        if bar is not None:
            bar.close()  # before any message: not on the bar's line
        if learning is not None:
            learning.close()
        envs.close()
    finish(cfg, ckpt, tlog, run, log)
    return ckpt


def finish(cfg: DQNConfig, ckpt_path: Path, tlog: TrainingLog, run: Run, log) -> None:
    """Learning curve, the Testing phase (greedy episodes on held-out seeds), Finished.

    A signal in the Testing phase stops it after the episode under way: training is
    done and saved by then (:class:`~lanesim.agents.dqn.stopping.TrainingInterrupted`
    with ``finished``)."""
    curve = tlog.plot()
    if cfg.test_episodes:
        log("Testing: greedy episodes on held-out seeds")
        env = LanesimEnv(cfg.scenario, overrides=scenario_overrides(cfg))
        try:
            policy = load_policy(str(ckpt_path), env.observation_space)
            with StopRequests() as stop:
                for k in range(cfg.test_episodes):
                    row = run_episode(env, policy, 10_000 + cfg.seed, k)
                    tlog.episode({**row, "step": run.step, "episode": k, "epsilon": 0.0,
                                  "loss": math.nan, "steps_per_s": math.nan,
                                  "updates_per_s": math.nan, "phase": "test"})
                    log(f"  test episode {k}: {row['avg_speed_kmh']:.1f} km/h, "
                        f"{row['lane_changes']} lane changes, {row['collisions']} collisions")
                    if stop.signal is not None:
                        raise TrainingInterrupted(stop.signal, run.step, cfg.total_steps,
                                                  ckpt_path, curve, finished=True)
        finally:
            env.close()
    log(f"Finished: {run.step} steps, {run.episode} episodes, checkpoint {ckpt_path}")
