"""``lanesim train``: train the DQN on a scenario and write checkpoints.

Writes ``OUT/checkpoint.pt`` (atomically, every ``--checkpoint-every`` steps and
at the end), ``OUT/training.csv`` (one row per episode), ``OUT/learning_curve.png``
and ``OUT/config.json``. ``--resume OUT`` continues a stopped run from its
checkpoint; ``--init-from CKPT [--freeze-conv]`` starts from another model's
weights (transfer learning). ``--backend ray --actors N [--address ADDR]``
trains Ape-X style: N simulation actors on Ray feed one learner (a local Ray
without ``--address``; ``--address auto`` joins a running cluster).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lanesim.atomic import check_output_folder
from lanesim.cli.common import non_negative_int, positive_int
from lanesim.errors import LanesimError


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the DQN agent", description=__doc__)
    p.add_argument("scenario", nargs="?", default="highway3/dense")
    p.add_argument("--obs", choices=("image", "sensor", "both"), default="both")
    p.add_argument("--arch", choices=("seed", "compact"), default="compact")
    p.add_argument("--dueling", action="store_true")
    p.add_argument("--preset", choices=("default", "seed"), default="default",
                   help="'seed': the seed study's hyperparameters")
    p.add_argument("--steps", type=positive_int, default=200_000)
    p.add_argument("--num-envs", type=positive_int, default=1)
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--learning-starts", type=non_negative_int)
    p.add_argument("--buffer-size", type=positive_int)
    p.add_argument("--checkpoint-every", type=positive_int, default=10_000)
    p.add_argument("--test-episodes", type=non_negative_int, default=2)
    p.add_argument("--safety", choices=("sumo", "none"), default="sumo")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR")
    p.add_argument("--init-from", metavar="CKPT", help="start from this checkpoint's weights")
    p.add_argument("--freeze-conv", action="store_true", help="with --init-from: fix the convs")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="'ray': Ape-X-style actors on Ray feeding one learner")
    p.add_argument("--actors", type=positive_int, default=2, help="Ray simulation actors")
    p.add_argument("--address", help="Ray cluster address ('auto', 'ray://host:10001')")
    p.set_defaults(func=main)


def _check_fit(cfg, init_from: str | None) -> None:
    """Scenario, observation and --init-from checkpoint, checked before a file is written.

    Training writes ``config.json`` and ``training.csv`` as it starts; a scenario
    or checkpoint mistake found only then would leave them behind half a run.
    """
    from agents.dqn import check_signature, load_checkpoint, scenario_overrides
    from lanesim.env import HighwayEnv

    env = HighwayEnv(cfg.scenario, overrides=scenario_overrides(cfg))  # SUMO does not start
    try:
        if init_from:
            check_signature(load_checkpoint(init_from), env.observation_space,
                            f"--init-from {init_from}")
    finally:
        env.close()


def main(options: argparse.Namespace) -> int:
    try:
        from agents.dqn import DQNConfig, seed_preset, train
    except ModuleNotFoundError as err:
        raise LanesimError("train", f"cannot import {err.name}", "install torch") from None
    from lanesim.scenario import resolve_scenario_path

    if options.resume is None and options.out is None:
        raise LanesimError("train", "no output folder", "give --out DIR (or --resume DIR)")
    if options.freeze_conv and not options.init_from:
        raise LanesimError("--freeze-conv", "needs --init-from",
                           "give the checkpoint to start from")
    resolve_scenario_path(options.scenario)  # a bad name fails before anything is written
    fields = dict(scenario=options.scenario, obs=options.obs, arch=options.arch,
                  dueling=options.dueling, total_steps=options.steps,
                  num_envs=options.num_envs, seed=options.seed,
                  checkpoint_every=options.checkpoint_every,
                  test_episodes=options.test_episodes, safety=options.safety,
                  freeze_conv=options.freeze_conv)
    for key in ("learning_starts", "buffer_size"):
        if getattr(options, key) is not None:
            fields[key] = getattr(options, key)
    cfg = seed_preset(**fields) if options.preset == "seed" else DQNConfig(**fields)
    cfg.validate()
    out = options.resume or options.out
    if options.resume is None and (out / "checkpoint.pt").exists():
        raise LanesimError(out, "already holds a training run",
                           f"continue it with --resume {out}, or choose another --out")
    check_output_folder(out, "--resume" if options.resume else "--out")
    if options.resume is None:
        _check_fit(cfg, options.init_from)
    if options.backend == "ray":
        from agents.distributed import DistributedConfig, train_distributed

        if options.num_envs != 1:
            raise LanesimError("--num-envs", "the Ray backend runs one env per actor",
                               "use --actors N instead")
        train_distributed(cfg, DistributedConfig(actors=options.actors, address=options.address),
                          out, resume=options.resume is not None, init_from=options.init_from,
                          quiet=options.quiet)
        return 0
    if options.address:
        raise LanesimError("--address", "needs --backend ray", "add --backend ray")
    train(cfg, out, resume=options.resume is not None, init_from=options.init_from,
          quiet=options.quiet)
    return 0
