"""DQN pieces with hand-computed answers: targets, replay stacking, ε schedule."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.learner import double_dqn_targets
from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.agents.dqn.train import linear_epsilon

SIG = {"image": [[3, 2, 2], "uint8"], "sensor": [[3, 4], "float32"], "ego": [[2], "float32"]}


class TableQ(nn.Module):
    """Q values looked up from the ego vector's first entry (a state id)."""

    def __init__(self, table):
        super().__init__()
        self.table = torch.tensor(table, dtype=torch.float32)

    def forward(self, obs):
        return self.table[obs["ego"][:, 0].long()]


def test_double_dqn_target_terminal_vs_truncated():
    online = TableQ([[0, 0], [1.0, 5.0], [7.0, 2.0]])  # picks a*=1 in state 1, a*=0 in 2
    target = TableQ([[0, 0], [10.0, 20.0], [30.0, 40.0]])
    batch = {
        "next_obs": {"ego": np.array([[1, 0], [2, 0], [1, 0]], np.float32)},
        "reward": np.array([1.0, 2.0, 3.0], np.float32),
        "terminated": np.array([False, False, True]),
    }
    y = double_dqn_targets(online, target, batch, 0.9, torch.device("cpu")).numpy()
    # Row 0: 1 + 0.9·Q_target(s=1, a*=1) = 1 + 18; row 1: 2 + 0.9·Q_target(2, a*=0) = 2 + 27.
    # Row 2 is a crash (terminated): no bootstrap. A truncation is *not* terminated, so it
    # bootstraps like rows 0 and 1.
    assert y == pytest.approx([19.0, 29.0, 3.0])


def test_double_dqn_target_uses_the_n_step_discount():
    online = TableQ([[0, 0], [1.0, 5.0]])
    target = TableQ([[0, 0], [10.0, 20.0]])
    batch = {"next_obs": {"ego": np.array([[1, 0], [1, 0]], np.float32)},
             "reward": np.array([1.0, 2.0], np.float32),
             "terminated": np.array([False, False]),
             "discount": np.array([0.25, 0.5], np.float32)}
    y = double_dqn_targets(online, target, batch, 0.5, torch.device("cpu")).numpy()
    # γ^k per row instead of γ: 1 + 0.25·20 and 2 + 0.5·20.
    assert y == pytest.approx([6.0, 12.0])


def test_n_step_replay_sums_rewards_and_stops_at_episode_ends():
    """Three episodes in one stream, γ = 0.5, n = 3 (ego[0] names each observation):
    A: 1 →2→ 2 →3→ 3 →4→ 4 (a crash);  B: 11 →1→ 12 →1→ 13 (a time limit: the next
    episode starts after it);  C: 21 →7→ 22 →8→ 23 →9→ 24 →10→ 25 (still running)."""
    mem = ReplayMemory(100, SIG, streams=1)
    episodes = [(1, [(2, 2.0), (3, 3.0), (4, 4.0)], True),
                (11, [(12, 1.0), (13, 1.0)], False),
                (21, [(22, 7.0), (23, 8.0), (24, 9.0), (25, 10.0)], False)]
    for first, steps, crash in episodes:
        mem.add_observation(0, frame(first), first=True)
        for k, (t, r) in enumerate(steps):
            mem.add_transition(0, action=0, reward=r, terminated=crash and k == len(steps) - 1,
                               next_obs=frame(t))
    batch = mem.sample(400, np.random.default_rng(1), gamma=0.5, n_step=3)
    got = {}
    for o, n, r, d, t in zip(batch["obs"]["ego"][:, 0], batch["next_obs"]["ego"][:, 0],
                             batch["reward"], batch["discount"], batch["terminated"],
                             strict=True):
        got[int(o)] = (int(n), float(r), float(d), bool(t))
    assert got == {
        1: (4, 2 + 0.5 * 3 + 0.25 * 4, 0.125, True),  # three rewards up to the crash
        2: (4, 3 + 0.5 * 4, 0.25, True),              # the crash comes first
        3: (4, 4.0, 0.5, True),
        11: (13, 1 + 0.5 * 1, 0.25, False),           # the time limit: bootstrap from 13
        12: (13, 1.0, 0.5, False),
        21: (24, 7 + 0.5 * 8 + 0.25 * 9, 0.125, False),
        22: (25, 8 + 0.5 * 9 + 0.25 * 10, 0.125, False),
        23: (25, 9 + 0.5 * 10, 0.25, False),          # 25 is the newest: no reward after it
        24: (25, 10.0, 0.5, False),
    }
    one = mem.sample(400, np.random.default_rng(1), gamma=0.5)  # n = 1: plain transitions
    assert set(one["discount"].tolist()) == {0.5}
    assert {(int(o), int(n)) for o, n in zip(one["obs"]["ego"][:, 0],
                                             one["next_obs"]["ego"][:, 0], strict=True)} \
        == {(1, 2), (2, 3), (3, 4), (11, 12), (12, 13), (21, 22), (22, 23), (23, 24),
            (24, 25)}


def frame(t: int) -> dict[str, np.ndarray]:
    """An observation whose newest frames carry the time index t."""
    return {"image": np.full((3, 2, 2), t, np.uint8),
            "sensor": np.full((3, 4), t / 255.0, np.float32),
            "ego": np.array([t, 0], np.float32)}


def test_replay_stacks_frames_and_stops_at_episode_starts():
    mem = ReplayMemory(100, SIG, streams=1)
    mem.add_observation(0, frame(1), first=True)
    for t in (2, 3, 4):
        mem.add_transition(0, action=t % 2, reward=float(t), terminated=t == 4,
                           next_obs=frame(t))
    mem.add_observation(0, frame(11), first=True)  # a new episode
    mem.add_transition(0, 1, 0.5, False, frame(12))
    assert mem.bytes_per_transition() < 100
    # Slot of o=3 (index 2): stack (1, 2, 3); next: (2, 3, 4).
    obs = mem._obs(np.array([0]), np.array([2]))
    assert obs["image"][0, :, 0, 0].tolist() == [1, 2, 3]
    assert np.rint(obs["sensor"][0, :, 0] * 255).tolist() == [1, 2, 3]
    # First slot of an episode repeats its first frame: (1, 1, 1).
    assert mem._obs(np.array([0]), np.array([0]))["image"][0, :, 0, 0].tolist() == [1, 1, 1]
    # New episode's second observation must not reach back into the old episode.
    assert mem._obs(np.array([0]), np.array([5]))["image"][0, :, 0, 0].tolist() == [11, 11, 12]
    # The final observation (o=4, slot 3) has no transition; o=4 → o=11 is never sampled.
    valid = mem._valid(np.zeros(6, np.int64), np.arange(6))
    assert valid.tolist() == [True, True, True, False, True, False]
    batch = mem.sample(64, np.random.default_rng(0), gamma=0.99)
    pairs = {(int(o[0]), int(n[0])) for o, n in zip(batch["obs"]["ego"],
                                                   batch["next_obs"]["ego"], strict=True)}
    assert pairs <= {(1, 2), (2, 3), (3, 4), (11, 12)}
    ends = {int(o[0]): bool(t) for o, t in zip(batch["obs"]["ego"], batch["terminated"],
                                               strict=True)}
    assert ends.get(3) is True and ends.get(1) is False


def test_replay_wraps_without_mixing_old_frames():
    mem = ReplayMemory(5, SIG, streams=1)
    mem.add_observation(0, frame(1), first=True)
    for t in range(2, 9):
        mem.add_transition(0, 0, 0.0, False, frame(t))
    # Slots now hold 6, 7, 8, 4, 5 (cursor at slot 3, the oldest: o=4).
    oldest = mem._obs(np.array([0]), np.array([3]))["image"][0, :, 0, 0].tolist()
    assert oldest == [4, 4, 4]  # its past was overwritten: repeat, never wrap to 8
    assert mem._obs(np.array([0]), np.array([1]))["image"][0, :, 0, 0].tolist() == [5, 6, 7]
    assert not mem._valid(np.array([0]), np.array([2]))[0]  # o=8 has no next yet


def test_linear_epsilon_schedule():
    cfg = DQNConfig(total_steps=1000, learning_starts=100, epsilon_start=1.0,
                    epsilon_end=0.1, epsilon_fraction=0.5)
    assert linear_epsilon(cfg, 0) == 1.0
    assert linear_epsilon(cfg, 100) == 1.0
    assert linear_epsilon(cfg, 350) == pytest.approx(0.55)
    assert linear_epsilon(cfg, 600) == pytest.approx(0.1)
    assert linear_epsilon(cfg, 1000) == pytest.approx(0.1)


def test_training_log_from_an_older_version_gets_the_new_columns(tmp_path):
    from lanesim.agents.dqn.training import TrainingLog

    (tmp_path / "training.csv").write_text("step,episode,return\n10,1,5.0\n")
    log = TrainingLog(tmp_path, resume=True)
    log.episode({"step": 20, "episode": 2, "return": 6.0, "avg_speed_kmh": 80.0,
                 "overtakes": 1, "lane_changes": 0, "actor": 1})
    import pandas as pd

    df = pd.read_csv(tmp_path / "training.csv")
    assert list(df.columns) == TrainingLog.FIELDS
    assert df["step"].tolist() == [10, 20] and df["actor"].isna().tolist() == [True, False]
