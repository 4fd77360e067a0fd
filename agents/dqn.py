"""Deep Q-learning for the lanesim ego: config → networks → replay → learner → loop.

Read top to bottom, in the manner of CleanRL's ``dqn.py``:

1. :class:`DQNConfig` — every hyperparameter, with a one-line docstring each;
   :func:`seed_preset` gives the seed study's values.
2. Networks — ``seed``: Nature-DQN convolutions on the image stack, an LSTM(512)
   over the stacked sensor frames, concatenated into a dense 512 and the Q head
   (optionally dueling); ``compact``: a small CPU-friendly version of the same
   shape, in numbered revisions (``net_version``) so older checkpoints keep
   their network. Either works with image-only, sensor-only or both inputs (the ego
   vector is always appended when the env provides it); ``obs="kinematics"`` puts
   an MLP on highway-env's kinematics table instead.
3. :class:`ReplayMemory` — stores each frame once (uint8: images as they are,
   sensor rays quantised to 1/255 of the range) per env stream and rebuilds the
   stacks when sampling; an episode's first frame is repeated before its start,
   as the env does at reset. Terminal and truncated transitions are kept apart:
   the learner bootstraps through time limits, never through crashes.
4. :class:`Learner` — Double DQN with a target network, Huber loss, gradient
   clipping; also used by the distributed trainer, so the update exists once.
5. :func:`train` — the loop: Observing (random actions fill the memory) →
   Training (ε-greedy, linear ε schedule) → Testing (greedy episodes) →
   Finished, with a progress bar, a CSV row per episode, a learning-curve PNG,
   TensorBoard scalars when tensorboard is installed, and atomic checkpoints
   holding everything needed to resume.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import random
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

# Checkpoints live in their own module; load_policy and policy_overrides are
# re-exported because the agent registry names them as agents.dqn:load_policy.
from agents.checkpoint import (  # noqa: F401
    BUNDLED_CHECKPOINT,
    CHECKPOINT_NAME,
    check_signature,
    checkpoint_config,
    load_checkpoint,
    load_policy,
    policy_overrides,
    save_checkpoint,
    space_signature,
)
from lanesim.atomic import atomic_open, atomic_path, write_text
from lanesim.errors import LanesimError

OBS_KINDS = ("image", "sensor", "both", "kinematics")
COMPACT_VERSIONS = (1, 2)
CPU = torch.device("cpu")


# -- 1. configuration ----------------------------------------------------------


@dataclass
class DQNConfig:
    """Hyperparameters of one training run."""

    scenario: str = "highway3/dense"
    """scenario the agent trains on (bundled name or TOML path)"""
    obs: str = "both"
    """inputs: 'image', 'sensor' or 'both' (plus the ego vector), or 'kinematics'
    (highway-env's table of the nearest vehicles, through an MLP, plus the ego vector)"""
    arch: str = "compact"
    """network: 'seed' (Nature-DQN conv + LSTM 512) or 'compact' (CPU-friendly)"""
    dueling: bool = False
    """dueling value/advantage head"""
    total_steps: int = 200_000
    """environment steps (decisions) to train for, over all envs"""
    num_envs: int = 1
    """parallel environments (AsyncVectorEnv, spawn)"""
    seed: int = 0
    """seeds torch, numpy, exploration and the environments"""
    buffer_size: int = 100_000
    """replay memory capacity in transitions"""
    learning_starts: int = 5_000
    """Observing phase: random steps before the first update"""
    train_frequency: int = 4
    """env steps per gradient update"""
    batch_size: int = 32
    """transitions per gradient update"""
    gamma: float = 0.99
    """discount factor"""
    learning_rate: float = 2.5e-4
    """Adam learning rate"""
    adam_eps: float = 1.5e-4
    """Adam epsilon (the seed preset uses the seed study's 1e-2)"""
    target_update_steps: int = 2_000
    """env steps between target-network copies"""
    epsilon_start: float = 1.0
    """exploration rate at the start of training"""
    epsilon_end: float = 0.1
    """exploration rate at the end of the schedule"""
    epsilon_fraction: float = 0.4
    """fraction of total_steps over which ε falls linearly"""
    max_grad_norm: float = 10.0
    """gradient clipping (L2 norm)"""
    checkpoint_every: int = 10_000
    """env steps between checkpoints"""
    test_episodes: int = 2
    """greedy episodes in the Testing phase"""
    safety: str = "sumo"
    """ego safety mode while training ('sumo' or 'none')"""
    freeze_conv: bool = False
    """keep the image convolutions fixed (transfer learning)"""
    net_version: int = 2
    """compact network revision: 1 the original (16c8s4-32c4s2 convs, 256 wide), 2 leaner
    (8c4s4-16c3s2 convs, 128 wide; 2-3x cheaper updates); checkpoints without it are 1"""
    torch_threads: int = 1
    """learner's torch threads; 0: the cores the env processes leave free. 2 threads
    were 1.45x faster on an idle 2-core machine but 5-10x slower on a busy one"""

    def validate(self) -> DQNConfig:
        checks = [
            (self.obs in OBS_KINDS, "obs", f"one of {', '.join(OBS_KINDS)}"),
            (self.arch in ("seed", "compact"), "arch", "'seed' or 'compact'"),
            (self.net_version in COMPACT_VERSIONS, "net_version",
             f"one of {', '.join(map(str, COMPACT_VERSIONS))}"),
            (self.torch_threads >= 0, "torch_threads", "at least 0 (0: automatic)"),
            (self.safety in ("sumo", "none"), "safety", "'sumo' or 'none'"),
            (self.total_steps >= 1, "total_steps", "at least 1"),
            (self.num_envs >= 1, "num_envs", "at least 1"),
            (self.batch_size >= 1, "batch_size", "at least 1"),
            (self.buffer_size >= self.batch_size, "buffer_size", "at least batch_size"),
            (0 < self.gamma <= 1, "gamma", "in (0, 1]"),
            (0 <= self.epsilon_end <= self.epsilon_start <= 1, "epsilon", "0 ≤ end ≤ start ≤ 1"),
            (0 < self.epsilon_fraction <= 1, "epsilon_fraction", "in (0, 1]"),
            (self.train_frequency >= 1, "train_frequency", "at least 1"),
        ]
        for ok, key, allowed in checks:
            if not ok:
                raise LanesimError("train", f"{key} = {getattr(self, key, '?')!r} is not allowed",
                                   f"{key} must be {allowed}")
        return self


def seed_preset(**changes) -> DQNConfig:
    """The seed study's values: replay 100k, 50k observing, target every 10k, ..."""
    base = dict(arch="seed", buffer_size=100_000, learning_starts=50_000,
                target_update_steps=10_000, batch_size=32, gamma=0.99, learning_rate=2.5e-4,
                adam_eps=1e-2, epsilon_start=1.0, epsilon_end=0.1)
    base.update(changes)
    return DQNConfig(**base)


def linear_epsilon(cfg: DQNConfig, step: int) -> float:
    """ε at ``step``: start → end over epsilon_fraction of training, then flat."""
    span = max(1, int(cfg.epsilon_fraction * cfg.total_steps))
    progress = min(1.0, max(0, step - cfg.learning_starts) / span)
    return cfg.epsilon_start + progress * (cfg.epsilon_end - cfg.epsilon_start)


def scenario_overrides(cfg: DQNConfig) -> dict:
    """The env settings a config needs: which observation parts, which safety mode."""
    return {"observation": {"image": cfg.obs in ("image", "both"),
                            "sensor": cfg.obs in ("sensor", "both"), "ego": True,
                            "kinematics": cfg.obs == "kinematics"},
            "ego": {"safety": cfg.safety}}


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


# -- 3. replay memory ------------------------------------------------------------


class ReplayMemory:
    """Frames stored once per env stream; stacks rebuilt on sampling.

    Slot ``i`` of a stream holds the newest frame of observation ``o_i``, the
    ego vector, whether ``o_i`` starts an episode, and — once the next
    observation arrived — the action, reward and end flags of ``o_i → o_{i+1}``.
    A final observation of an episode gets a slot with no transition; the next
    episode starts in the slot after it.
    """

    def __init__(self, capacity: int, signature: dict[str, list], streams: int = 1) -> None:
        self.streams = streams
        self.size = max(2, capacity // streams)
        self.stack = {k: signature[k][0][0] for k in ("image", "sensor") if k in signature}
        self.frames: dict[str, np.ndarray] = {}
        if "image" in signature:
            _, h, w = signature["image"][0]
            self.frames["image"] = np.zeros((streams, self.size, h, w), np.uint8)
        if "sensor" in signature:
            self.frames["sensor"] = np.zeros((streams, self.size, signature["sensor"][0][1]),
                                             np.uint8)
        self.ego = (np.zeros((streams, self.size, signature["ego"][0][0]), np.float32)
                    if "ego" in signature else None)
        self.kinematics = (np.zeros((streams, self.size, *signature["kinematics"][0]),
                                    np.float32) if "kinematics" in signature else None)
        self.first = np.zeros((streams, self.size), bool)
        self.has_transition = np.zeros((streams, self.size), bool)
        self.action = np.zeros((streams, self.size), np.int64)
        self.reward = np.zeros((streams, self.size), np.float32)
        self.terminated = np.zeros((streams, self.size), bool)
        self.written = np.zeros((streams, self.size), bool)
        self.cursor = np.zeros(streams, np.int64)  # next slot to write
        self.current = np.full(streams, -1, np.int64)  # slot of the latest observation
        self.count = 0

    def bytes_per_transition(self) -> float:
        arrays = [*self.frames.values(), self.first, self.has_transition, self.action,
                  self.reward, self.terminated, self.written]
        if self.ego is not None:
            arrays.append(self.ego)
        if self.kinematics is not None:
            arrays.append(self.kinematics)
        return sum(a.nbytes for a in arrays) / (self.streams * self.size)

    def add_observation(self, stream: int, obs: dict[str, np.ndarray], first: bool) -> None:
        """Store the newest frame of ``obs`` (a single env's observation)."""
        i = int(self.cursor[stream])
        if "image" in self.frames:
            self.frames["image"][stream, i] = obs["image"][-1]
        if "sensor" in self.frames:
            self.frames["sensor"][stream, i] = np.rint(obs["sensor"][-1] * 255)
        if self.ego is not None:
            self.ego[stream, i] = obs["ego"]
        if self.kinematics is not None:
            self.kinematics[stream, i] = obs["kinematics"]
        self.first[stream, i] = first
        self.has_transition[stream, i] = False
        self.written[stream, i] = True
        self.current[stream] = i
        self.cursor[stream] = (i + 1) % self.size

    def add_transition(self, stream: int, action: int, reward: float, terminated: bool,
                       next_obs: dict[str, np.ndarray]) -> None:
        """Record ``o → next_obs`` for the stream's latest observation, then store next_obs."""
        i = int(self.current[stream])
        self.action[stream, i] = action
        self.reward[stream, i] = reward
        self.terminated[stream, i] = terminated
        self.add_observation(stream, next_obs, first=False)
        self.has_transition[stream, i] = True
        self.count = min(self.count + 1, self.streams * self.size)

    def _valid(self, stream: np.ndarray, index: np.ndarray) -> np.ndarray:
        nxt = (index + 1) % self.size
        # The next slot must hold o_{i+1}: written, not a new episode's start, not the
        # slot about to be overwritten (the cursor).
        return (self.has_transition[stream, index] & self.written[stream, nxt]
                & ~self.first[stream, nxt] & (nxt != self.cursor[stream]))

    def _stacked(self, key: str, stream: np.ndarray, index: np.ndarray) -> np.ndarray:
        depth = self.stack[key]
        frames = self.frames[key]
        # Images are stacked frame-last in memory and handed out as a (N, stack, H, W)
        # view of that: the channels-last layout the convolutions run in, without a
        # transposing copy of each batch.
        images = frames.ndim == 4
        out = np.empty((len(index), *frames.shape[2:], depth) if images
                       else (len(index), depth, *frames.shape[2:]), frames.dtype)
        layers = np.moveaxis(out, -1, 1) if images else out
        idx = index.copy()
        started = np.zeros(len(index), bool)  # reached this episode's first frame
        for k in range(depth - 1, -1, -1):
            layers[:, k] = frames[stream, idx]
            started |= self.first[stream, idx]
            back = (idx - 1) % self.size
            # Before an episode's first frame, or where older frames were overwritten
            # (``idx`` is the oldest slot, the cursor), the stack repeats that frame.
            blocked = started | ~self.written[stream, back] | (idx == self.cursor[stream])
            idx = np.where(blocked, idx, back)
        return layers

    def _obs(self, stream: np.ndarray, index: np.ndarray) -> dict[str, np.ndarray]:
        obs = {}
        if "image" in self.frames:
            obs["image"] = self._stacked("image", stream, index)
        if "sensor" in self.frames:
            obs["sensor"] = self._stacked("sensor", stream, index).astype(np.float32) / 255.0
        if self.ego is not None:
            obs["ego"] = self.ego[stream, index]
        if self.kinematics is not None:
            obs["kinematics"] = self.kinematics[stream, index]
        return obs

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, Any]:
        streams = np.empty(0, np.int64)
        index = np.empty(0, np.int64)
        while len(index) < batch_size:
            s = rng.integers(0, self.streams, batch_size * 2)
            i = rng.integers(0, self.size, batch_size * 2)
            ok = self._valid(s, i)
            streams, index = np.concatenate([streams, s[ok]]), np.concatenate([index, i[ok]])
        streams, index = streams[:batch_size], index[:batch_size]
        nxt = (index + 1) % self.size
        return {"obs": self._obs(streams, index), "next_obs": self._obs(streams, nxt),
                "action": self.action[streams, index], "reward": self.reward[streams, index],
                "terminated": self.terminated[streams, index]}


# -- 4. learner --------------------------------------------------------------------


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

    Truncated transitions (time limit) are not terminal: they bootstrap.
    """
    with torch.no_grad():
        next_obs = to_tensors(batch["next_obs"], device)
        best = online(next_obs).argmax(dim=1, keepdim=True)
        next_q = target(next_obs).gather(1, best).squeeze(1)
        reward = torch.as_tensor(batch["reward"], device=device)
        done = torch.as_tensor(batch["terminated"], device=device, dtype=torch.float32)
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


# -- 5. the training loop ----------------------------------------------------------------


def make_env(scenario: str, overrides: dict, worker: bool = False):
    """A thunk for the vector env (CleanRL's make_env): the agent never sees libsumo.

    In a ``worker`` process (one env each) OpenCV and torch keep to one thread
    before any work starts: with their default pools every worker spread over
    all cores, and two workers ran slower than one in-process env.
    """
    def thunk():
        if worker:
            import cv2

            cv2.setNumThreads(1)
            torch.set_num_threads(1)
        from lanesim.env import HighwayEnv

        return HighwayEnv(scenario, overrides=overrides)
    return thunk


def make_vector_env(cfg: DQNConfig, num_envs: int) -> gym.vector.VectorEnv:
    parallel = num_envs > 1
    fns = [make_env(cfg.scenario, scenario_overrides(cfg), worker=parallel)
           for _ in range(num_envs)]
    if parallel:
        return gym.vector.AsyncVectorEnv(fns, context="spawn")
    return gym.vector.SyncVectorEnv(fns)


def learner_threads(cfg: DQNConfig) -> int:
    """torch threads for the learner: as set, or the cores the env workers leave free.

    One env runs in the learner's process, taking turns with it, so the learner
    may use every core; N worker processes step while the learner updates.
    """
    if cfg.torch_threads:
        return cfg.torch_threads
    workers = cfg.num_envs if cfg.num_envs > 1 else 0
    return max(1, (os.cpu_count() or 1) - workers)


def _single(obs: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
    return {key: value[k] for key, value in obs.items()}


class Collector:
    """Steps a vector env ε-greedily and writes what happens into a replay sink.

    The sink has ReplayMemory's ``add_observation`` / ``add_transition``: the
    single-process trainer passes its memory, a distributed actor a recorder
    whose events the learner replays into its memory. Stream ``k`` is env ``k``.
    """

    def __init__(self, envs: gym.vector.VectorEnv, sink, rng: np.random.Generator) -> None:
        self.envs, self.sink, self.rng = envs, sink, rng
        self.n = envs.num_envs

    def reset(self, seeds: list[int]) -> None:
        self.obs, infos = self.envs.reset(seed=seeds)
        for k in range(self.n):
            self.sink.add_observation(k, _single(self.obs, k), first=True)
        self.mask = infos["action_mask"]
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
        self.obs, self.mask = next_obs, infos["action_mask"]
        return finished


class TrainingLog:
    """``training.csv``: one row per finished episode; plus the learning curve PNG."""

    FIELDS = ["step", "episode", "return", "avg_speed_kmh", "distance_m", "overtakes",
              "lane_changes", "collisions", "reason", "epsilon", "loss", "steps_per_s",
              "updates_per_s", "phase", "actor", "actor_steps_per_s", "actor_restarts"]

    def __init__(self, folder: Path, resume: bool, resume_step: int | None = None) -> None:
        self.path = folder / "training.csv"
        self.folder = folder
        if not resume or not self.path.exists():
            with self.path.open("w", newline="") as f:
                csv.DictWriter(f, fieldnames=self.FIELDS).writeheader()
        else:
            self._rewrite(resume_step)
        self.tb = None
        try:  # TensorBoard is optional
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(folder / "tensorboard"))
        except Exception:
            self.tb = None
        self.recent: deque = deque(maxlen=20)

    def _rewrite(self, resume_step: int | None) -> None:
        """Before a resumed run appends: drop the rows logged after the checkpoint it
        resumes from (those episodes are run again, and would appear twice), and
        give a log written by an older lanesim today's columns."""
        with self.path.open(newline="") as f:
            reader = csv.DictReader(f)
            fields = reader.fieldnames
            rows = list(reader)
        kept = [r for r in rows if resume_step is None or not r.get("step")
                or int(float(r["step"])) <= resume_step]
        if fields == self.FIELDS and len(kept) == len(rows):
            return
        with atomic_open(self.path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.FIELDS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(kept)

    def episode(self, row: dict) -> None:
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=self.FIELDS, extrasaction="ignore").writerow(row)
        self.recent.append(row)
        if self.tb is not None:
            n = len(self.recent)
            for key in ("avg_speed_kmh", "overtakes", "lane_changes", "return"):
                self.tb.add_scalar(f"last{n}/{key}", sum(r[key] for r in self.recent) / n,
                                   row["step"])

    def plot(self) -> Path | None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import pandas as pd

        df = pd.read_csv(self.path)
        df = df[df["phase"].isin(("observe", "train"))]
        if df.empty:
            return None
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
        for ax, key, label in zip(axes, ("return", "avg_speed_kmh", "lane_changes"),
                                  ("episode return", "mean speed (km/h)", "lane changes"),
                                  strict=True):
            ax.plot(df["step"], df[key], ".", alpha=0.3, color="tab:blue")
            ax.plot(df["step"], df[key].rolling(20, min_periods=1).mean(), color="tab:red",
                    label="mean of last 20")
            ax.set_xlabel("environment steps")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0].legend()
        fig.tight_layout()
        path = self.folder / "learning_curve.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        return path


@dataclass
class Run:
    """A training run's learner and counters, fresh or restored from a checkpoint."""

    cfg: DQNConfig
    learner: Learner
    signature: dict
    n_actions: int
    rng: np.random.Generator
    step: int = 0
    episode: int = 0
    observe_until: int = 0
    ckpt_path: Path = Path()

    def checkpoint(self, epsilon: float) -> Path:
        return save_checkpoint(self.ckpt_path, self.learner, self.cfg, self.signature,
                               self.step, self.episode, epsilon, self.rng, self.n_actions)

    def maybe_update(self, memory: ReplayMemory, new_steps: int) -> float | None:
        """The learner's share of work for ``new_steps`` env steps: updates, target copies."""
        loss = None
        cfg = self.cfg
        before, self.step = self.step, self.step + new_steps
        if self.step < self.observe_until:
            return None
        updates = self.step // cfg.train_frequency - max(before, self.observe_until) \
            // cfg.train_frequency
        for _ in range(updates if memory.count >= cfg.batch_size else 0):
            loss = self.learner.update(memory.sample(cfg.batch_size, self.rng))
        if self.step // cfg.target_update_steps > before // cfg.target_update_steps:
            self.learner.sync_target()
        return loss


def start_run(cfg: DQNConfig, out: Path, observation_space: gym.spaces.Dict, n_actions: int,
              resume: bool, init_from: str | None, log) -> Run:
    """A new run, a resumed one (everything restored but the replay memory), or one
    whose weights start from another checkpoint (transfer learning)."""
    torch.set_num_threads(learner_threads(cfg))
    signature = space_signature(observation_space)
    ckpt_path = out / CHECKPOINT_NAME
    run = Run(cfg, Learner(cfg, signature, n_actions), signature, n_actions,
              np.random.default_rng(cfg.seed), observe_until=cfg.learning_starts,
              ckpt_path=ckpt_path)
    random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    if resume:
        state = load_checkpoint(ckpt_path)
        check_signature(state, observation_space, str(ckpt_path))
        learner = run.learner
        learner.online.load_state_dict(state["online"])
        learner.target.load_state_dict(state["target"])
        learner.optimizer.load_state_dict(state["optimizer"])
        learner.updates = state["updates"]
        run.step, run.episode = state["step"], state["episode"]
        run.rng.bit_generator.state = state["rng"]["numpy"]
        random.setstate(state["rng"]["python"])
        torch.set_rng_state(state["rng"]["torch"])
        # The replay memory is not in the checkpoint (it would be hundreds of MB):
        # refill part of it (acting at ε = 1, as any observing phase) before updating again.
        run.observe_until = run.step + min(cfg.learning_starts, 2_000)
    elif init_from:
        init = load_checkpoint(init_from)
        check_signature(init, observation_space, str(init_from))
        try:
            missing = run.learner.online.load_state_dict(init["online"], strict=False)
        except RuntimeError:  # same names, other shapes: another network
            raise LanesimError(init_from, "its network does not fit this run's",
                               "train with the same --arch as the checkpoint") from None
        run.learner.sync_target()
        log(f"initialised from {init['path']} (not loaded: {missing.missing_keys or 'none'})")
    return run


def resolve_config(cfg: DQNConfig, out: Path, resume: bool,
                   init_from: str | None = None) -> DQNConfig:
    """On resume the saved config wins (only a larger step budget is taken); a run
    initialised from a checkpoint takes that checkpoint's network revision."""
    cfg.validate()
    if resume:
        saved = checkpoint_config(load_checkpoint(out / CHECKPOINT_NAME))
        cfg = dataclasses.replace(saved, total_steps=max(cfg.total_steps, saved.total_steps))
    elif init_from:
        source = checkpoint_config(load_checkpoint(init_from))
        if source.arch == cfg.arch:
            cfg = dataclasses.replace(cfg, net_version=source.net_version)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "config.json", json.dumps(dataclasses.asdict(cfg), indent=2))
    return cfg


def train(cfg: DQNConfig, out: Path, resume: bool = False, init_from: str | None = None,
          quiet: bool = False, log=print, on_step=None) -> Path:
    """Train (or resume) into ``out``; returns the final checkpoint's path.

    ``on_step(run)``, if given, is called after every step of the envs (benchmarks).
    """
    from tqdm import tqdm

    cfg = resolve_config(cfg, out, resume, init_from)
    envs = make_vector_env(cfg, cfg.num_envs)
    try:
        run = start_run(cfg, out, envs.single_observation_space,
                        int(envs.single_action_space.n), resume, init_from, log)
        memory = ReplayMemory(cfg.buffer_size, run.signature, cfg.num_envs)
        tlog = TrainingLog(out, resume=resume, resume_step=run.step if resume else None)
        log(f"replay memory: {memory.bytes_per_transition():.0f} bytes per transition, "
            f"{memory.bytes_per_transition() * cfg.buffer_size / 2**20:.0f} MiB for "
            f"{cfg.buffer_size} transitions")
        collector = Collector(envs, memory, run.rng)
        collector.reset([cfg.seed * 1000 + run.episode + k for k in range(cfg.num_envs)])
        loss, epsilon = math.nan, 1.0

        def learn() -> None:  # runs while the env workers simulate a step
            nonlocal loss
            new_loss = run.maybe_update(memory, cfg.num_envs)
            loss = loss if new_loss is None else new_loss

        t_start, steps_start, updates_start = time.perf_counter(), run.step, run.learner.updates
        bar = tqdm(total=cfg.total_steps, initial=run.step, disable=quiet, unit="step",
                   desc="Observing" if run.step < run.observe_until else "Training")
        while run.step < cfg.total_steps:
            epsilon = 1.0 if run.step < run.observe_until else linear_epsilon(cfg, run.step)
            finished = collector.step(run.learner.online, epsilon, while_stepping=learn)
            bar.update(cfg.num_envs)
            if run.step >= run.observe_until:
                bar.set_description("Training")
            elapsed = max(time.perf_counter() - t_start, 1e-9)
            for kpi in finished:
                run.episode += 1
                tlog.episode({
                    **kpi, "step": run.step, "episode": run.episode,
                    "epsilon": round(epsilon, 4), "loss": loss,
                    "steps_per_s": round((run.step - steps_start) / elapsed, 1),
                    "updates_per_s": round((run.learner.updates - updates_start) / elapsed, 1),
                    "phase": "observe" if run.step < run.observe_until else "train",
                    "actor": kpi["stream"]})
                bar.set_postfix(speed_kmh=f"{kpi['avg_speed_kmh']:.1f}", eps=f"{epsilon:.2f}")
            if run.step % cfg.checkpoint_every < cfg.num_envs:
                run.checkpoint(epsilon)
            if on_step is not None:
                on_step(run)
        bar.close()
        ckpt = run.checkpoint(epsilon)
    finally:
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
