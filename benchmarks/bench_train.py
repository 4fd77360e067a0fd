"""DQN training throughput: env steps/s collecting alone and while training.

Two tables on ``highway3/dense`` (resets included, rates over the timed steps):

1. **Collection** — ε = 1 (random allowed actions), no learning, frames written
   to a replay memory as in training: one in-process env, and two env worker
   processes (``AsyncVectorEnv``, spawn) with each worker kept to one OpenCV and
   one torch thread (as ``lanesim.agents.dqn.envs.make_env`` does) and, for comparison, with
   the libraries' default thread pools (as before); and 4 and 6 spread egos of one
   SUMO (``--vector-env egos``: :class:`lanesim.env.vector.LanesimVectorEnv`).
2. **Training** — :func:`lanesim.agents.dqn.train.train` with the default replay ratio (one
   update of batch 32 every 4 env steps) for ``--steps`` steps after a 500-step
   observing phase, with 1 and 2 envs, the learner inline (``learner_lag = 0``:
   updates between env steps, one env in-process; the default) and in its
   thread (:mod:`lanesim.agents.dqn.pipeline`, ``learner_lag = 8``; envs in worker
   processes); env steps/s
   and updates/s of the training phase only; and with 4 and 6 spread egos of one SUMO
   (``vector_env = "egos"``, no worker processes), learner inline.

Each cell is the median of ``--repeats`` runs. Run:
``.venv/bin/python benchmarks/bench_train.py [--steps 2000 --collect-steps 600 --repeats 3]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from lanesim.agents.dqn.checkpoint import space_signature
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.envs import make_env, make_vector_env, scenario_overrides
from lanesim.agents.dqn.pipeline import MEASURED_LAG
from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.agents.dqn.train import Collector, train

INPUTS = {"image+sensor": "both", "sensor": "sensor"}


#: Spread egos of one SUMO (``--vector-env egos``) measured beside the worker processes:
#: highway3's 6 km route holds six 900 m traffic windows.
EGO_COUNTS = (4, 6)


def vector_env(cfg: DQNConfig, how: str) -> gym.vector.VectorEnv:
    if how.endswith("egos, one SUMO"):
        return make_vector_env(DQNConfig(obs=cfg.obs, vector_env="egos"), int(how.split()[0]))
    if how == "1 in-process":
        return make_vector_env(cfg, 1)
    if how == "2 workers":
        return make_vector_env(cfg, 2)
    fns = [make_env(cfg.scenario, scenario_overrides(cfg), worker=False) for _ in range(2)]
    return gym.vector.AsyncVectorEnv(fns, context="spawn")


def collect_rate(obs: str, how: str, steps: int, seed: int) -> float:
    """Env steps/s of ε = 1 collection into a replay memory (env start excluded)."""
    cfg = DQNConfig(obs=obs)
    envs = vector_env(cfg, how)
    try:
        memory = ReplayMemory(20_000, space_signature(envs.single_observation_space),
                              envs.num_envs)
        collector = Collector(envs, memory, np.random.default_rng(seed))
        collector.reset([seed * 10 + k for k in range(envs.num_envs)])
        for _ in range(20):  # first steps after the start: caches, page faults
            collector.step(None, 1.0)
        t0 = time.perf_counter()
        for _ in range(steps // envs.num_envs):
            collector.step(None, 1.0)
        return (steps // envs.num_envs) * envs.num_envs / (time.perf_counter() - t0)
    finally:
        envs.close()


def train_rate(obs: str, num_envs: int, lag: int, steps: int,
               seed: int, vector: str = "processes") -> tuple[float, float]:
    """Env steps/s and updates/s of the training phase (observing excluded)."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = DQNConfig(obs=obs, num_envs=num_envs, total_steps=steps + 500,
                        learning_starts=500, buffer_size=20_000, test_episodes=0,
                        checkpoint_every=10**9, seed=seed, learner_lag=lag,
                        vector_env=vector)
        marks: list[tuple[float, int, int]] = []
        train(cfg, Path(tmp), quiet=True, log=lambda *_: None,
              on_step=lambda run: marks.append((time.perf_counter(), run.step,
                                                run.learner.updates)))
    start = next(m for m in marks if m[1] >= 500)
    end = marks[-1]
    seconds = end[0] - start[0]
    return (end[1] - start[1]) / seconds, (end[2] - start[2]) / seconds


def median(values: list[float]) -> float:
    return statistics.median(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="training steps per run")
    parser.add_argument("--collect-steps", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args()
    print(f"highway3/dense, compact network, medians of {args.repeats}; "
          f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"\ncollection only (ε = 1, {args.collect_steps} steps), env steps/s")
    print(f"| {'inputs':12s} | {'envs':28s} | {'steps/s':>8s} | {'vs 1 env':>8s} |")
    print(f"|{'-' * 14}|{'-' * 30}|{'-' * 10}|{'-' * 10}|")
    for inputs, obs in INPUTS.items():
        one = None
        for how in ("1 in-process", "2 workers", "2 workers, default threads",
                    *(f"{k} egos, one SUMO" for k in EGO_COUNTS)):
            rate = median([collect_rate(obs, how, args.collect_steps, seed)
                           for seed in range(1, args.repeats + 1)])
            one = one or rate
            print(f"| {inputs:12s} | {how:28s} | {rate:8.0f} | {rate / one:7.2f}× |", flush=True)
    if args.skip_training:
        return
    print(f"\ntraining ({args.steps} steps after 500 observing, 1 update / 4 steps, batch 32)")
    print(f"| {'inputs':12s} | {'envs':>7s} | {'learner':22s} | {'env steps/s':>11s} | "
          f"{'updates/s':>9s} | {'vs first':>8s} |")
    print(f"|{'-' * 14}|{'-' * 9}|{'-' * 24}|{'-' * 13}|{'-' * 11}|{'-' * 10}|")
    for inputs, obs in INPUTS.items():
        first = None
        configs = [(n, lag, "processes") for n in (1, 2) for lag in (0, MEASURED_LAG)]
        configs += [(k, 0, "egos") for k in EGO_COUNTS]
        for num_envs, lag, vector in configs:
            runs = [train_rate(obs, num_envs, lag, args.steps, seed, vector)
                    for seed in range(1, args.repeats + 1)]
            sps, ups = median([r[0] for r in runs]), median([r[1] for r in runs])
            first = first or sps
            learner = "inline" if lag == 0 else f"thread, lag {lag}"
            envs = f"{num_envs} egos" if vector == "egos" else f"{num_envs:4d}"
            print(f"| {inputs:12s} | {envs:>7s} | {learner:22s} | {sps:11.0f} | "
                  f"{ups:9.1f} | {sps / first:7.2f}× |", flush=True)


if __name__ == "__main__":
    main()
