"""Stable-Baselines3 on lanesim: a DQN with an evaluation env beside the training env.

Any Gymnasium learner works with ``lanesim/Highway-v0``; this is the shortest
complete example with SB3 (``pip install -e ".[dev]"`` brings it). It trains
``DQN("MultiInputPolicy")`` on the ``Dict`` observation (SB3 puts a CNN on the
image stack and an MLP on the rest), evaluates on a second env in the same
process with ``EvalCallback`` (the second env uses TraCI, the first libsumo:
``backend="auto"``), and saves the model. Run:

    .venv/bin/python examples/sb3_dqn.py --steps 20000 --out runs/sb3_dqn

``--obs kinematics`` trains on highway-env's kinematics table instead (SB3
flattens it into an MLP). The defaults are small so the script finishes in minutes on a laptop; a
model that drives well needs ~10^5 steps.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import lanesim  # noqa: F401  (registers lanesim/Highway-v0)

#: ``--obs`` choices → the ``[observation]`` overrides that select them.
OBSERVATIONS = {
    "image+sensor": {"image": True, "sensor": True, "ego": True},
    "sensor": {"image": False, "sensor": True, "ego": True},
    "kinematics": {"image": False, "sensor": False, "ego": False, "kinematics": True},
}


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--env-id", default="lanesim/Highway-v0", help="registered lanesim env")
    p.add_argument("--obs", choices=sorted(OBSERVATIONS), default="image+sensor",
                   help="observation parts to train on")
    p.add_argument("--steps", type=int, default=20_000, help="environment steps to train")
    p.add_argument("--learning-starts", type=int, default=1_000,
                   help="steps of random play before the first gradient update")
    p.add_argument("--buffer-size", type=int, default=20_000, help="replay memory transitions")
    p.add_argument("--eval-every", type=int, default=5_000, help="steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=3, help="episodes per evaluation")
    p.add_argument("--episode-s", type=float, default=60.0, help="episode duration (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the learner and the envs")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (SUMO and the renderer need a core too)")
    p.add_argument("--out", type=Path, default=Path("runs/sb3_dqn"),
                   help="folder for the model, eval log and best model")
    return p.parse_args(args)


def make_env(options: argparse.Namespace) -> gym.Env:
    overrides = {"observation": OBSERVATIONS[options.obs],
                 "episode": {"duration_s": options.episode_s}}
    return gym.make(options.env_id, overrides=overrides)


def main(options: argparse.Namespace) -> Path:
    """Train, evaluate along the way, save; returns the saved model's path."""
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(options.threads)
    train_env = Monitor(make_env(options))
    eval_env = Monitor(make_env(options))  # a second simulation in this process: TraCI
    try:
        model = DQN("MultiInputPolicy", train_env, buffer_size=options.buffer_size,
                    learning_starts=options.learning_starts, train_freq=4,
                    target_update_interval=1_000, exploration_fraction=0.3,
                    seed=options.seed, verbose=0)
        evaluation = EvalCallback(eval_env, n_eval_episodes=options.eval_episodes,
                                  eval_freq=options.eval_every,
                                  log_path=str(options.out), best_model_save_path=str(options.out),
                                  deterministic=True)
        model.learn(total_timesteps=options.steps, callback=evaluation)
        path = options.out / "model.zip"
        model.save(path)
    finally:
        train_env.close()
        eval_env.close()
    print(f"saved {path}; best mean eval reward {evaluation.best_mean_reward:.2f}")
    return path


if __name__ == "__main__":
    main(get_options())
