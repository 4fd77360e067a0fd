"""Stable-Baselines3 PPO on lanesim, with an evaluation env and EvalCallback.

The on-policy counterpart of ``examples/sb3_dqn.py``: ``PPO("MultiInputPolicy")``
on the ``Dict`` observation (SB3 puts a CNN on the image stack and an MLP on the
sensor and ego vector; ``--obs sensor`` drops the image for a faster, MLP-only
run). ``EvalCallback`` scores the deterministic policy on a second env in the
same process every ``--eval-every`` steps (the second simulation uses TraCI, the
first libsumo: ``backend="auto"``), logs ``evaluations.npz`` and keeps the best
model. Needs stable-baselines3 (``pip install -e ".[dev]"`` brings it). Run:

    .venv/bin/python examples/sb3_ppo.py --steps 20000 --out runs/sb3_ppo
    .venv/bin/python examples/sb3_ppo.py --quick --out runs/sb3_ppo_quick   # ~30 s

The defaults are small so the script finishes in minutes; a policy that drives
well needs far more steps (see the docs' results pages for what the bundled DQN
reaches).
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
}
#: The defaults ``--quick`` sets: a few hundred steps, short episodes, one evaluation episode.
QUICK = {"steps": 256, "n_steps": 128, "batch_size": 64, "eval_every": 128,
         "eval_episodes": 1, "episode_s": 10.0, "obs": "sensor"}


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--env-id", default="lanesim/Highway-v0", help="registered lanesim env")
    p.add_argument("--obs", choices=sorted(OBSERVATIONS), default="image+sensor",
                   help="observation parts to train on")
    p.add_argument("--steps", type=int, default=20_000, help="environment steps to train")
    p.add_argument("--n-steps", type=int, default=512, help="steps collected per PPO update")
    p.add_argument("--batch-size", type=int, default=64, help="minibatch size")
    p.add_argument("--eval-every", type=int, default=2_048, help="steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=3, help="episodes per evaluation")
    p.add_argument("--episode-s", type=float, default=60.0, help="episode duration (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the learner and the envs")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (SUMO and the renderer need a core too)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke run; changes the defaults to " +
                   ", ".join(f"{k}={v}" for k, v in QUICK.items()))
    p.add_argument("--out", type=Path, default=Path("runs/sb3_ppo"),
                   help="folder for the model, eval log and best model")
    if p.parse_known_args(args)[0].quick:
        p.set_defaults(**QUICK)  # flags given beside --quick still win
    return p.parse_args(args)


def make_env(options: argparse.Namespace) -> gym.Env:
    overrides = {"observation": OBSERVATIONS[options.obs],
                 "episode": {"duration_s": options.episode_s}}
    return gym.make(options.env_id, overrides=overrides)


def main(options: argparse.Namespace) -> Path:
    """Train, evaluate along the way, save; returns the saved model's path."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(options.threads)
    train_env = Monitor(make_env(options))
    eval_env = Monitor(make_env(options))  # a second simulation in this process: TraCI
    try:
        model = PPO("MultiInputPolicy", train_env, n_steps=options.n_steps,
                    batch_size=options.batch_size, seed=options.seed, verbose=0)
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
    print(f"saved {path}; best mean eval reward {evaluation.best_mean_reward:.2f} "
          f"(evaluations: {options.out / 'evaluations.npz'})")
    return path


if __name__ == "__main__":
    main(get_options())
