"""The DQN replay memory: each frame stored once, stacks rebuilt when sampling.

Frames are kept per env stream as uint8 (images as they are, sensor rays
quantised to 1/255 of the range); a sampled observation's stack is rebuilt from
the frames before it, and an episode's first frame is repeated before its start,
as the env does at reset. Terminal and truncated transitions are kept apart:
the learner bootstraps through time limits, never through crashes. Both the
single-process trainer and the distributed learner (one stream per actor) use it.

Sampling is uniform by default; :meth:`ReplayMemory.prioritize` turns on
proportional prioritised replay (Schaul et al. 2016): a
:class:`~lanesim.agents.dqn.sum_tree.SumTree` over the slots, new transitions at
the highest priority so far, :meth:`ReplayMemory.sample_prioritized` drawing ∝
priority with importance-sampling weights, and
:meth:`ReplayMemory.update_priorities` after each update.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from lanesim.agents.dqn.sum_tree import SumTree


class ReplayMemory:
    """Frames stored once per env stream; stacks rebuilt on sampling.

    Slot ``i`` of a stream holds the newest frame of observation ``o_i``, the
    ego vector, whether ``o_i`` starts an episode, and — once the next
    observation arrived — the action, reward and end flags of ``o_i → o_{i+1}``.
    A final observation of an episode gets a slot with no transition; the next
    episode starts in the slot after it.
    """

    def __init__(self, capacity: int, signature: dict[str, list], streams: int = 1,
                 masks: int = 0) -> None:
        self.streams = streams
        self.size = max(2, capacity // streams)
        self.stack = {k: signature[k][0][0] for k in ("image", "sensor") if k in signature}
        arrays = {name: np.zeros(shape, dtype)
                  for name, (shape, dtype) in self.layout(capacity, signature, streams).items()}
        self.frames: dict[str, np.ndarray] = {k: arrays.pop(k) for k in ("image", "sensor")
                                              if k in arrays}
        self.ego = arrays.pop("ego", None)
        self.kinematics = arrays.pop("kinematics", None)
        self.first = arrays["first"]
        self.has_transition = arrays["has_transition"]
        self.action = arrays["action"]
        self.reward = arrays["reward"]
        self.terminated = arrays["terminated"]
        self.written = arrays["written"]
        self.cursor = np.zeros(streams, np.int64)  # next slot to write
        self.current = np.full(streams, -1, np.int64)  # slot of the latest observation
        self.count = 0
        #: Prioritised replay's tree over slot ``stream * size + index`` (None: uniform).
        self.priorities: SumTree | None = None
        #: With ``masks`` (the number of actions): each slot's safe actions
        #: (:meth:`set_mask`), handed out as a batch's ``safe`` (None: not kept).
        self.safe = np.zeros((streams, self.size, masks), bool) if masks else None
        self.alpha = self.eps = 0.0
        self.max_priority = 1.0  # of the tree's values, (|δ| + ε)^α

    @staticmethod
    def layout(capacity: int, signature: dict[str, list], streams: int = 1
               ) -> dict[str, tuple[tuple[int, ...], type]]:
        """Every array a memory of ``capacity`` holds: name → (shape, dtype)."""
        size = max(2, capacity // streams)
        arrays: dict[str, tuple[tuple[int, ...], type]] = {}
        if "image" in signature:
            _, h, w = signature["image"][0]
            arrays["image"] = ((streams, size, h, w), np.uint8)
        if "sensor" in signature:
            arrays["sensor"] = ((streams, size, signature["sensor"][0][1]), np.uint8)
        if "ego" in signature:
            arrays["ego"] = ((streams, size, signature["ego"][0][0]), np.float32)
        if "kinematics" in signature:
            arrays["kinematics"] = ((streams, size, *signature["kinematics"][0]), np.float32)
        for name, dtype in (("first", bool), ("has_transition", bool), ("action", np.int64),
                            ("reward", np.float32), ("terminated", bool), ("written", bool)):
            arrays[name] = ((streams, size), dtype)
        return arrays

    @classmethod
    def bytes_needed(cls, capacity: int, signature: dict[str, list], streams: int = 1) -> int:
        """The bytes a memory of ``capacity`` allocates, known before it does."""
        return sum(math.prod(shape) * np.dtype(dtype).itemsize
                   for shape, dtype in cls.layout(capacity, signature, streams).values())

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
        if self.priorities is not None:  # the slot's old transition is gone
            self.priorities.set(stream * self.size + i, 0.0)

    def set_mask(self, stream: int, safe: np.ndarray) -> None:
        """The actions the safety layer allowed in the stream's latest observation."""
        self.safe[stream, self.current[stream]] = safe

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
        if self.priorities is not None:  # new transitions are replayed at least once soon
            self.priorities.set(stream * self.size + i, self.max_priority)

    def _valid(self, stream: np.ndarray, index: np.ndarray) -> np.ndarray:
        nxt = (index + 1) % self.size
        # The next slot must hold o_{i+1}: written, not a new episode's start, not the
        # slot about to be overwritten (the cursor).
        return (self.has_transition[stream, index] & self.written[stream, nxt]
                & ~self.first[stream, nxt] & (nxt != self.cursor[stream]))

    def _stacked(self, key: str, stream: np.ndarray, index: np.ndarray) -> np.ndarray:
        depth = self.stack[key]
        frames = self.frames[key]
        layers: list[np.ndarray] = []  # newest first
        idx = index.copy()
        started = np.zeros(len(index), bool)  # reached this episode's first frame
        for _ in range(depth):
            layers.append(frames[stream, idx])
            started |= self.first[stream, idx]
            back = (idx - 1) % self.size
            # Before an episode's first frame, or where older frames were overwritten
            # (``idx`` is the oldest slot, the cursor), the stack repeats that frame.
            blocked = started | ~self.written[stream, back] | (idx == self.cursor[stream])
            idx = np.where(blocked, idx, back)
        layers.reverse()
        if frames.ndim == 3:  # sensor rays: (N, stack, rays)
            return np.stack(layers, axis=1)
        # Images are stacked frame-last (OpenCV interleaves the frames: ~2x numpy's
        # strided copy) and handed out as a (N, stack, H, W) view of that: the
        # channels-last layout the convolutions run in, without a transposing copy.
        n, h, w = layers[0].shape
        out = cv2.merge([layer.reshape(n * h, w) for layer in layers]).reshape(n, h, w, depth)
        return np.moveaxis(out, -1, 1)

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

    def sample(self, batch_size: int, rng: np.random.Generator, *, gamma: float,
               n_step: int = 1) -> dict[str, Any]:
        """A batch of transitions; with ``n_step`` > 1, n-step ones.

        An n-step transition from ``o_i`` sums ``γ^k·r_{i+k}`` over the next ``n_step``
        rewards of its stream and ends at ``o_{i+n}``, or earlier where the episode
        ended: at a crash (``terminated``: nothing to bootstrap) or where the stream
        has no further transition yet (a time limit, or the newest slot), which
        bootstraps from the observation reached. ``discount`` is ``γ^k`` for the ``k``
        rewards summed, what the learner multiplies the next value by.
        """
        streams = np.empty(0, np.int64)
        index = np.empty(0, np.int64)
        while len(index) < batch_size:
            s = rng.integers(0, self.streams, batch_size * 2)
            i = rng.integers(0, self.size, batch_size * 2)
            ok = self._valid(s, i)
            streams, index = np.concatenate([streams, s[ok]]), np.concatenate([index, i[ok]])
        return self._batch(streams[:batch_size], index[:batch_size], gamma, n_step)

    def _batch(self, streams: np.ndarray, index: np.ndarray, gamma: float,
               n_step: int) -> dict[str, Any]:
        """The (n-step) transitions starting at slots ``index`` of ``streams``."""
        batch_size = len(index)
        reward = self.reward[streams, index].copy()
        terminated = self.terminated[streams, index].copy()
        discount = np.full(batch_size, gamma, np.float32)
        end = (index + 1) % self.size
        going = ~terminated
        for _ in range(n_step - 1):
            going &= self._valid(streams, end)
            if not going.any():
                break
            reward = np.where(going, reward + discount * self.reward[streams, end], reward)
            stop = going & self.terminated[streams, end]
            terminated |= stop
            discount = np.where(going, discount * gamma, discount).astype(np.float32)
            end = np.where(going, (end + 1) % self.size, end)
            going &= ~stop
        batch = {"obs": self._obs(streams, index), "next_obs": self._obs(streams, end),
                 "action": self.action[streams, index], "reward": reward.astype(np.float32),
                 "terminated": terminated, "discount": discount}
        if self.safe is not None:
            batch["safe"] = self.safe[streams, index]
        return batch

    # -- prioritised replay (Schaul et al. 2016, proportional variant) ---------------

    def prioritize(self, alpha: float, eps: float) -> None:
        """Sample ∝ priority from now on: priority ``(|δ| + eps)^alpha`` of a transition's
        latest TD error ``δ``; the transitions held now, never replayed, start at the
        highest priority (1 at first). Calling it again changes nothing."""
        if self.priorities is not None:
            return
        self.alpha, self.eps = alpha, eps
        self.priorities = SumTree(self.streams * self.size)
        held = np.flatnonzero(self.has_transition.reshape(-1))
        self.priorities.set(held, self.max_priority)

    def sample_prioritized(self, batch_size: int, rng: np.random.Generator, *, gamma: float,
                           n_step: int = 1, beta: float) -> dict[str, Any]:
        """A batch as :meth:`sample` gives, drawn ∝ priority (stratified over the total),
        with ``weights``: the importance-sampling weights ``(N·P(i))^-beta`` divided by
        the batch's largest (so they only ever scale an update down), and ``slots``,
        the transitions' places for :meth:`update_priorities`."""
        tree = self.priorities
        assert tree is not None, "prioritize() first"
        while True:
            slots = tree.sample(batch_size, rng)
            streams, index = np.divmod(slots, self.size)
            ok = self._valid(streams, index)
            if ok.all():
                break
            # A slot whose next observation is not there (yet) is no transition now:
            # out of the draw until add_transition gives it one again.
            tree.set(slots[~ok], 0.0)
        batch = self._batch(streams, index, gamma, n_step)
        probability = tree.get(slots) / tree.total
        held = max(self.count, 1)
        weights = (held * probability) ** -beta
        batch["weights"] = (weights / weights.max()).astype(np.float32)
        batch["slots"] = slots
        return batch

    def update_priorities(self, slots: np.ndarray, td_errors: np.ndarray) -> None:
        """Priorities ``(|δ| + eps)^alpha`` for the transitions just replayed."""
        assert self.priorities is not None, "prioritize() first"
        priority = (np.abs(np.asarray(td_errors, np.float64)) + self.eps) ** self.alpha
        still = self.has_transition.reshape(-1)[slots]  # not overwritten since sampled
        self.priorities.set(slots[still], priority[still])
        if still.any():
            self.max_priority = max(self.max_priority, float(priority[still].max()))
