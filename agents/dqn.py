"""Deep Q-learning for the lanesim ego: config → networks → learner → loop.

Read top to bottom, in the manner of CleanRL's ``dqn.py`` (which, like this file,
imports its replay buffer):

1. :class:`~agents.dqn_config.DQNConfig` — every hyperparameter, each an
   :func:`~lanesim.config.option` with its doc and rules (in :mod:`agents.dqn_config`,
   which needs no torch: ``lanesim train`` derives its flags from it);
   :func:`~agents.dqn_config.seed_preset` gives the seed study's values; the ε
   schedule and the env settings a config asks for.
2. Networks — ``seed``: Nature-DQN convolutions on the image stack, an LSTM(512)
   over the stacked sensor frames, concatenated into a dense 512 and the Q head
   (optionally dueling); ``compact``: a small CPU-friendly version of the same
   shape, in numbered revisions (``net_version``) so older checkpoints keep
   their network. Either works with image-only, sensor-only or both inputs (the ego
   vector is always appended when the env provides it); ``obs="kinematics"`` puts
   an MLP on highway-env's kinematics table instead.
3. :class:`Learner` — Double DQN with a target network, Huber loss, gradient
   clipping; also used by the distributed trainer, so the update exists once.
4. :func:`train` — the loop: :mod:`agents.envs` makes the vector env, a
   :class:`Collector` stepping it ε-greedily (with ``shield``, only among the
   actions the safety layer of :mod:`agents.shield` allows) into the replay memory;
   Observing (random actions fill the memory) → Training (ε-greedy, linear ε
   schedule) → Testing (greedy episodes) → Finished, with a progress bar.

Elsewhere: :mod:`agents.pipeline` — the learner's side of the loop, inline or in a
thread beside the envs; :mod:`agents.replay` — the replay memory (each frame stored once,
stacks rebuilt when sampling; time limits bootstrap, crashes do not);
:mod:`agents.training` — the run's bookkeeping (config resolution, resume,
``training.csv``, TensorBoard, the learning curve); :mod:`agents.checkpoint` —
atomic checkpoints holding everything needed to resume, and the greedy policy.
"""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from agents.checkpoint import CHECKPOINT_NAME, load_policy, space_signature
from agents.dqn_config import DQNConfig
from agents.envs import env_processes, learner_threads, make_vector_env, scenario_overrides
from agents.pipeline import Learning, start_learning
from agents.replay import ReplayMemory
from agents.shield import SafetyShield, ShieldConfig, shielded
from agents.training import Run, TrainingLog, resolve_config, restore

CPU = torch.device("cpu")

# -- 1. configuration (DQNConfig itself: agents/dqn_config.py, so the CLI needs no torch) --


def linear_epsilon(cfg: DQNConfig, step: int) -> float:
    """ε at ``step``: start → end over epsilon_fraction of training, then flat."""
    span = max(1, int(cfg.epsilon_fraction * cfg.total_steps))
    progress = min(1.0, max(0, step - cfg.learning_starts) / span)
    return cfg.epsilon_start + progress * (cfg.epsilon_end - cfg.epsilon_start)


def make_shield(cfg: DQNConfig) -> SafetyShield | None:
    """The safety layer a run trains behind (``cfg.shield``), set for its scenario."""
    if not cfg.shield:
        return None
    from agents.checkpoint import shield_settings

    return SafetyShield(ShieldConfig(**shield_settings(cfg)))


# -- 2. networks -----------------------------------------------------------------


class QNetwork(nn.Module):
    """Image branch + sensor branch + ego vector → dense → Q values (or dueling).

    Images enter as uint8 (or as floats already scaled to [0, 1] by
    :func:`to_tensors`) and run through the convolutions in channels-last layout,
    which roughly halves their backward pass on CPU.
    """

    def __init__(self, signature: dict[str, list], n_actions: int, arch: str = "compact",
                 dueling: bool = False, net_version: int = 2) -> None:
        super().__init__()
        self.keys = sorted(signature)
        self.arch, self.dueling = arch, dueling
        lean = arch == "compact" and net_version >= 2
        width = 0
        self.conv: nn.Module | None = None
        if "image" in signature:
            stack, h, w = signature["image"][0]
            if arch == "seed":  # Nature DQN (Mnih et al. 2015)
                self.conv = nn.Sequential(
                    nn.Conv2d(stack, 32, 8, 4), nn.ReLU(), nn.Conv2d(32, 64, 4, 2), nn.ReLU(),
                    nn.Conv2d(64, 64, 3, 1), nn.ReLU(), nn.Flatten())
            elif lean:  # non-overlapping 4×4 patches first: a fifth of revision 1's work
                self.conv = nn.Sequential(
                    nn.Conv2d(stack, 8, 4, 4), nn.ReLU(), nn.Conv2d(8, 16, 3, 2), nn.ReLU(),
                    nn.Flatten())
            else:
                self.conv = nn.Sequential(
                    nn.Conv2d(stack, 16, 8, 4), nn.ReLU(), nn.Conv2d(16, 32, 4, 2), nn.ReLU(),
                    nn.Flatten())
            with torch.no_grad():
                width += self.conv(torch.zeros(1, stack, h, w)).shape[1]
            self.conv.to(memory_format=torch.channels_last)
        self.channels_last = self.conv is not None
        self.sensor_rnn: nn.LSTM | None = None
        self.sensor_mlp: nn.Module | None = None
        if "sensor" in signature:
            stack, rays = signature["sensor"][0]
            if arch == "seed":  # an LSTM over the stacked sensor frames, as in the seed
                self.sensor_rnn = nn.LSTM(rays, 512, batch_first=True)
                width += 512
            else:
                sensor_width = 128 if lean else 256
                self.sensor_mlp = nn.Sequential(nn.Flatten(), nn.Linear(stack * rays,
                                                                        sensor_width), nn.ReLU())
                width += sensor_width
        self.kinematics_mlp: nn.Module | None = None
        if "kinematics" in signature:  # highway-env's (vehicles, features) table
            vehicles, features = signature["kinematics"][0]
            kinematics_width = 128 if lean else 256
            self.kinematics_mlp = nn.Sequential(
                nn.Flatten(), nn.Linear(vehicles * features, kinematics_width), nn.ReLU())
            width += kinematics_width
        if "ego" in signature:
            width += signature["ego"][0][0]
        hidden = 512 if arch == "seed" else 128 if lean else 256
        self.body = nn.Sequential(nn.Linear(width, hidden), nn.ReLU())
        if dueling:
            self.value = nn.Linear(hidden, 1)
            self.advantage = nn.Linear(hidden, n_actions)
        else:
            self.head = nn.Linear(hidden, n_actions)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        features = []
        if self.conv is not None:
            image = obs["image"]
            if image.dtype == torch.uint8:
                image = image.float().mul_(1 / 255)
            if self.channels_last:
                image = image.contiguous(memory_format=torch.channels_last)
            features.append(self.conv(image))
        if self.sensor_rnn is not None:
            _, (h, _) = self.sensor_rnn(obs["sensor"].float())
            features.append(h[-1])
        elif self.sensor_mlp is not None:
            features.append(self.sensor_mlp(obs["sensor"].float()))
        if self.kinematics_mlp is not None:
            features.append(self.kinematics_mlp(obs["kinematics"].float()))
        if "ego" in obs and "ego" in self.keys:
            features.append(obs["ego"].float())
        z = self.body(torch.cat(features, dim=1))
        if self.dueling:
            adv = self.advantage(z)
            return self.value(z) + adv - adv.mean(dim=1, keepdim=True)
        return self.head(z)

# -- 3. learner --------------------------------------------------------------------


def to_tensors(obs: dict[str, np.ndarray], device: torch.device) -> dict[str, torch.Tensor]:
    """Tensors for the network; uint8 images become [0, 1] floats once here, not in
    every forward pass that reads them (the online and the target net both do)."""
    tensors = {k: torch.as_tensor(v, device=device) for k, v in obs.items()}
    if "image" in tensors and tensors["image"].dtype == torch.uint8:
        tensors["image"] = tensors["image"].float().mul_(1 / 255)
    return tensors


def greedy_actions(net: nn.Module, obs: dict[str, np.ndarray], mask: np.ndarray | None,
                   device: torch.device = CPU) -> np.ndarray:
    """argmax_a Q(s, a) for a batch of observations, impossible actions excluded."""
    with torch.no_grad():
        q = net(to_tensors(obs, device)).cpu().numpy()
    if mask is not None:
        q = np.where(np.asarray(mask, bool), q, -np.inf)
    return q.argmax(axis=1)


def double_dqn_targets(online: nn.Module, target: nn.Module, batch: dict[str, Any],
                       gamma: float, device: torch.device) -> torch.Tensor:
    """y = r + γ·(1 − terminated)·Q_target(s', argmax_a Q_online(s', a)).

    Truncated transitions (time limit) are not terminal: they bootstrap. An n-step
    batch (:meth:`ReplayMemory.sample`) carries its rewards' sum in ``reward`` and
    ``γ^k`` in ``discount``, which then stands in for γ.
    """
    with torch.no_grad():
        next_obs = to_tensors(batch["next_obs"], device)
        best = online(next_obs).argmax(dim=1, keepdim=True)
        next_q = target(next_obs).gather(1, best).squeeze(1)
        reward = torch.as_tensor(batch["reward"], device=device)
        done = torch.as_tensor(batch["terminated"], device=device, dtype=torch.float32)
        if "discount" in batch:
            gamma = torch.as_tensor(batch["discount"], device=device)
        return reward + gamma * (1.0 - done) * next_q


def make_network(cfg: DQNConfig, signature: dict[str, list], n_actions: int) -> QNetwork:
    return QNetwork(signature, n_actions, cfg.arch, cfg.dueling, cfg.net_version)


class Learner:
    """Online and target networks, optimiser, and one Double-DQN update."""

    def __init__(self, cfg: DQNConfig, signature: dict[str, list], n_actions: int,
                 device: str = "cpu") -> None:
        self.cfg = cfg
        self.device = torch.device(device)
        self.online = make_network(cfg, signature, n_actions).to(self.device)
        self.target = make_network(cfg, signature, n_actions).to(self.device)
        self.target.load_state_dict(self.online.state_dict())
        # The fused Adam kernel does the whole step in one pass (measured 3 ms → 1 ms).
        self.optimizer = torch.optim.Adam(self._trainable(), lr=cfg.learning_rate,
                                          eps=cfg.adam_eps, fused=True)
        self.updates = 0

    def _trainable(self):
        for name, p in self.online.named_parameters():
            if self.cfg.freeze_conv and name.startswith("conv."):
                p.requires_grad_(False)
                continue
            yield p

    def update(self, batch: dict[str, Any]) -> float:
        y = double_dqn_targets(self.online, self.target, batch, self.cfg.gamma, self.device)
        q = self.online(to_tensors(batch["obs"], self.device))
        action = torch.as_tensor(batch["action"], device=self.device).unsqueeze(1)
        loss = F.smooth_l1_loss(q.gather(1, action).squeeze(1), y)  # Huber
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), self.cfg.max_grad_norm,
                                 foreach=True)
        self.optimizer.step()
        self.updates += 1
        return float(loss.item())

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    def act(self, obs: dict[str, np.ndarray], mask: np.ndarray | None) -> np.ndarray:
        return greedy_actions(self.online, obs, mask, self.device)

# -- 4. the training loop ----------------------------------------------------------------


def _single(obs: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
    return {key: value[k] for key, value in obs.items()}


class Collector:
    """Steps a vector env ε-greedily and writes what happens into a replay sink.

    The sink has ReplayMemory's ``add_observation`` / ``add_transition``: the
    single-process trainer passes its memory, a distributed actor a recorder
    whose events the learner replays into its memory. Stream ``k`` is env ``k``.
    """

    def __init__(self, envs: gym.vector.VectorEnv, sink, rng: np.random.Generator,
                 shield: SafetyShield | None = None) -> None:
        self.envs, self.sink, self.rng = envs, sink, rng
        self.n = envs.num_envs
        self.shield = shield  # explores and acts only among the actions it finds safe

    def _mask(self, obs: dict[str, np.ndarray], env_mask: np.ndarray) -> np.ndarray:
        if self.shield is None:
            return env_mask
        return shielded(env_mask, self.shield.masks(obs["sensor"], obs["ego"]))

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


def train(cfg: DQNConfig, out: Path, resume: bool = False, init_from: str | None = None,
          quiet: bool = False, log=print, on_step=None) -> Path:
    """Train (or resume) into ``out``; returns the final checkpoint's path.

    ``on_step(run)``, if given, is called after every step of the envs (benchmarks).
    """
    from tqdm import tqdm

    cfg = resolve_config(cfg, out, resume, init_from)
    envs = make_vector_env(cfg, cfg.num_envs, processes=env_processes(cfg))
    learning: Learning | None = None
    try:
        run = start_run(cfg, out, envs.single_observation_space,
                        int(envs.single_action_space.n), resume, init_from, log)
        memory = ReplayMemory(cfg.buffer_size, run.signature, cfg.num_envs)
        tlog = TrainingLog(out, resume=resume, resume_step=run.step if resume else None)
        log(f"replay memory: {memory.bytes_per_transition():.0f} bytes per transition, "
            f"{memory.bytes_per_transition() * cfg.buffer_size / 2**20:.0f} MiB for "
            f"{cfg.buffer_size} transitions")
        collector = Collector(envs, memory, run.rng, make_shield(cfg))
        collector.reset([cfg.seed * 1000 + run.episode + k for k in range(cfg.num_envs)])
        epsilon = 1.0
        learning = start_learning(run, memory, cfg.num_envs, lambda: make_network(
            cfg, run.signature, run.n_actions))
        run.start_clock()
        bar = tqdm(total=cfg.total_steps, initial=run.step, disable=quiet, unit="step",
                   desc="Observing" if run.observing else "Training")
        while run.step < cfg.total_steps:
            epsilon = 1.0 if run.observing else linear_epsilon(cfg, run.step)
            finished = collector.step(learning.acting_net(), epsilon,
                                      while_stepping=learning.step_done)
            bar.update(cfg.num_envs)
            if not run.observing:
                bar.set_description("Training")
            run.log_episodes(tlog, finished, epsilon, learning.loss)
            if finished:
                bar.set_postfix(speed_kmh=f"{finished[-1]['avg_speed_kmh']:.1f}",
                                eps=f"{epsilon:.2f}")
            if run.step % cfg.checkpoint_every < cfg.num_envs:
                learning.drain()
                run.checkpoint(epsilon)
            if on_step is not None:
                on_step(run)
        bar.close()
        learning.drain()
        ckpt = run.checkpoint(epsilon)
    finally:
        if learning is not None:
            learning.close()
        envs.close()
    finish(cfg, ckpt, tlog, run, log)
    return ckpt


def finish(cfg: DQNConfig, ckpt_path: Path, tlog: TrainingLog, run: Run, log) -> None:
    """Learning curve, the Testing phase (greedy episodes on held-out seeds), Finished."""
    from lanesim.env import HighwayEnv
    from lanesim.runner import run_episode

    tlog.plot()
    if cfg.test_episodes:
        log("Testing: greedy episodes on held-out seeds")
        env = HighwayEnv(cfg.scenario, overrides=scenario_overrides(cfg))
        try:
            policy = load_policy(str(ckpt_path), env.observation_space)
            for k in range(cfg.test_episodes):
                row = run_episode(env, policy, 10_000 + cfg.seed, k)
                tlog.episode({**row, "step": run.step, "episode": k, "epsilon": 0.0,
                              "loss": math.nan, "steps_per_s": math.nan,
                              "updates_per_s": math.nan, "phase": "test"})
                log(f"  test episode {k}: {row['avg_speed_kmh']:.1f} km/h, "
                    f"{row['lane_changes']} lane changes, {row['collisions']} collisions")
        finally:
            env.close()
    log(f"Finished: {run.step} steps, {run.episode} episodes, checkpoint {ckpt_path}")
