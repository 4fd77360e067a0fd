"""Train the bundled DQN checkpoint (the default `dqn` agent), reproducibly.

Fixed seed, highway3/dense, safety mode `sumo`, sensor + ego inputs, compact
network, 2 parallel envs. Writes the run to ``runs/bundled`` and copies the final
checkpoint to ``agents/checkpoints/dqn_highway3_dense.pt``. On this 2-core
machine it takes about an hour. Run: ``.venv/bin/python tools/train_bundled.py``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from agents.checkpoint import BUNDLED_CHECKPOINT
from agents.dqn import DQNConfig, train

CONFIG = DQNConfig(
    scenario="highway3/dense", obs="sensor", arch="compact", total_steps=150_000,
    num_envs=2, seed=7, buffer_size=100_000, learning_starts=5_000,
    train_frequency=4, batch_size=32, gamma=0.99, learning_rate=2.5e-4,
    target_update_steps=2_000, epsilon_start=1.0, epsilon_end=0.05,
    epsilon_fraction=0.4, checkpoint_every=10_000, test_episodes=2, safety="sumo")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/bundled"))
    parser.add_argument("--steps", type=int, default=CONFIG.total_steps)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args()
    cfg = DQNConfig(**{**CONFIG.__dict__, "total_steps": args.steps})
    ckpt = train(cfg, args.out, resume=args.resume, quiet=True)
    BUNDLED_CHECKPOINT.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ckpt, BUNDLED_CHECKPOINT)
    size_mb = BUNDLED_CHECKPOINT.stat().st_size / 1e6
    print(f"bundled checkpoint: {BUNDLED_CHECKPOINT} ({size_mb:.1f} MB)")


if __name__ == "__main__":
    main()
