"""``lanesim train``: train the DQN on a scenario and write checkpoints.

Writes ``OUT/checkpoint.pt`` (atomically, every ``--checkpoint-every`` steps and
at the end), ``OUT/training.csv`` (one row per episode), ``OUT/learning_curve.png``
and ``OUT/config.json``. ``--resume OUT`` continues a stopped run from its
checkpoint with its saved settings; ``--steps N`` with it sets the steps to have
trained in all (more or fewer than before; a run already past N is refused).
Ctrl-C or SIGTERM stops at the step under way, saves the checkpoint and the learning
curve, and prints the command that continues (exit status 130).
``--egos N`` trains one network on N egos driving together in the same traffic (each
ego's transitions in one replay memory; one SUMO, no worker processes).
``--init-from CKPT [--freeze-conv]`` starts from another model's weights (transfer
learning). ``--backend ray --actors N [--address ADDR]``
trains Ape-X style: N simulation actors on Ray feed one learner (a local Ray
without ``--address``; ``--address auto`` joins a running cluster).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import typing
from pathlib import Path

from lanesim.cli.common import finite_float, positive_int
from lanesim.core.atomic import check_output_folder
from lanesim.core.errors import LanesimError

#: DQNConfig fields with a flag of their own outside the derived ones.
_OWN_FLAGS = {"scenario"}
#: Older spellings kept working.
_ALIASES = {"total_steps": ["--steps"]}
#: How a flag's text becomes a field's value (bool fields are --x / --no-x); ranges and
#: choices are the config's own, checked when it is made.
_FLAG_TYPES = {int: int, float: finite_float, str: str}


def dqn_config_fields() -> list[dict]:
    """``DQNConfig``'s fields (name, type, default, doc, choices), read from their
    :func:`~lanesim.core.config.option` metadata. Flags are derived from these, as CleanRL
    derives its command line from its ``Args`` dataclass; :mod:`lanesim.agents.dqn.config`
    needs no torch, so ``lanesim --help`` does not wait for it."""
    try:
        from lanesim.agents.dqn.config import DQNConfig
    except ModuleNotFoundError as err:  # lanesim installed without the agents package
        if err.name not in ("agents", "lanesim.agents.dqn.config"):
            raise
        return []
    hints = typing.get_type_hints(DQNConfig)
    return [{"name": f.name, "type": hints[f.name], "default": f.default,
             "doc": f.metadata["doc"], "choices": f.metadata["choices"]}
            for f in dataclasses.fields(DQNConfig)]


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the DQN agent", description=__doc__)
    p.add_argument("scenario", nargs="?", default="highway3/dense",
                   help="bundled name or scenario .toml to train on")
    hyper = p.add_argument_group("DQNConfig (every field; the default is the dataclass's, "
                                 "or --preset's)")
    for f in dqn_config_fields():
        if f["name"] in _OWN_FLAGS:
            continue
        flags = [f"--{f['name'].replace('_', '-')}", *_ALIASES.get(f["name"], [])]
        help_text = f"{f['doc']} (default: {f['default']})"
        if f["type"] is bool:
            hyper.add_argument(*flags, dest=f["name"], action=argparse.BooleanOptionalAction,
                               default=None, help=help_text)
        else:
            hyper.add_argument(*flags, dest=f["name"], type=_FLAG_TYPES[f["type"]], default=None,
                               choices=f["choices"], help=help_text)
    p.add_argument("--egos", type=positive_int, metavar="N", default=None,
                   help="multi-agent training: one shared network drives N egos together in "
                        "the same traffic (each ego's transitions in the one replay memory); "
                        "short for --num-envs N --vector-env egos --placement together")
    p.add_argument("--preset", choices=("default", "original"), default="default",
                   help="'original': the original design's hyperparameters (flags override them)")
    p.add_argument("--out", type=Path, default=None, help="output folder")
    p.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR")
    p.add_argument("--init-from", metavar="CKPT", help="start from this checkpoint's weights")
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
    from lanesim.agents.dqn.checkpoint import check_signature, load_checkpoint
    from lanesim.agents.dqn.envs import scenario_overrides
    from lanesim.env import LanesimEnv

    env = LanesimEnv(cfg.scenario, overrides=scenario_overrides(cfg))  # SUMO does not start
    try:
        if init_from:
            check_signature(load_checkpoint(init_from), env.observation_space,
                            f"--init-from {init_from}", training=True)
    finally:
        env.close()


def main(options: argparse.Namespace) -> int:
    try:
        from lanesim.agents.dqn.config import DQNConfig, original_preset
        from lanesim.agents.dqn.train import train
    except ModuleNotFoundError as err:
        raise LanesimError("train", f"cannot import {err.name}", "install torch") from None
    from lanesim.core.bundled import resolve_scenario_path

    if options.resume is None and options.out is None:
        raise LanesimError("train", "no output folder", "give --out DIR (or --resume DIR)")
    if options.freeze_conv and not options.init_from:
        raise LanesimError("--freeze-conv", "needs --init-from",
                           "give the checkpoint to start from")
    resolve_scenario_path(options.scenario)  # a bad name fails before anything is written
    fields = {"scenario": options.scenario}
    for f in dqn_config_fields():
        value = getattr(options, f["name"], None)
        if value is not None and f["name"] not in _OWN_FLAGS:
            fields[f["name"]] = value
    if options.egos is not None:
        group = {"num_envs": options.egos, "vector_env": "egos", "placement": "together"}
        clash = [f"--{k.replace('_', '-')} {fields[k]}" for k, v in group.items()
                 if k in fields and fields[k] != v]
        if clash:
            raise LanesimError("--egos", f"means --num-envs {options.egos} --vector-env egos "
                               f"--placement together, not {', '.join(clash)}",
                               "give --egos alone, or the three options instead")
        fields.update(group)
    cfg = original_preset(**fields) if options.preset == "original" else DQNConfig(**fields)
    if options.resume is not None:
        cfg = _resumed_config(options.resume, options.total_steps)
    elif cfg.learning_starts >= cfg.total_steps:
        print(f"note: --steps {cfg.total_steps} ends inside the observing phase: no gradient "
              f"update will happen: learning starts at {cfg.learning_starts} "
              "(lower --learning-starts or raise --steps)")
    out = options.resume or options.out
    if options.resume is None and (out / "checkpoint.pt").exists():
        raise LanesimError(out, "already holds a training run",
                           f"continue it with --resume {out}, or choose another --out")
    check_output_folder(out, "--resume" if options.resume else "--out")
    if options.resume is None:
        _check_fit(cfg, options.init_from)
    if options.backend == "ray":
        from lanesim.agents.dqn.distributed import DistributedConfig, train_distributed

        if cfg.num_envs != 1:
            raise LanesimError("--num-envs", "the Ray backend runs one env per actor",
                               "use --actors N instead")
        try:
            train_distributed(cfg, DistributedConfig(actors=options.actors,
                                                     address=options.address),
                              out, resume=options.resume is not None,
                              init_from=options.init_from, quiet=options.quiet)
        except KeyboardInterrupt as stop:
            return _interrupted(stop, options, out, cfg.scenario)
        return 0
    if options.address:
        raise LanesimError("--address", "needs --backend ray", "add --backend ray")
    try:
        train(cfg, out, resume=options.resume is not None, init_from=options.init_from,
              quiet=options.quiet)
    except KeyboardInterrupt as stop:
        return _interrupted(stop, options, out, cfg.scenario)
    return 0


def _resumed_config(folder: Path, steps: int | None):
    """The config a resumed run trains with: its saved one, with ``--steps`` (the steps
    to have trained in all) if given; the run's other flags are its checkpoint's."""
    from lanesim.agents.dqn.checkpoint import CHECKPOINT_NAME, checkpoint_config, load_checkpoint

    saved = checkpoint_config(load_checkpoint(folder / CHECKPOINT_NAME))
    return dataclasses.replace(saved, total_steps=steps or saved.total_steps)


def _interrupted(stop: KeyboardInterrupt, options: argparse.Namespace, out: Path,
                 scenario: str) -> int:
    """Ctrl-C or SIGTERM: one line saying what was saved and the command that goes on."""
    from lanesim.agents.dqn.stopping import TrainingInterrupted

    if not isinstance(stop, TrainingInterrupted):  # before the loop, or a second signal
        raise stop
    if stop.finished:
        agent = shlex.quote(f"dqn:{stop.checkpoint}")
        line = (f"interrupted by {stop.signal_name} in the Testing phase: training had "
                f"finished ({stop.step} steps), {stop.saved()}; test the model with: "
                f"lanesim eval {shlex.quote(scenario)} --agent {agent}")
    else:
        command = ["lanesim", "train", "--resume", str(out)]
        if options.backend == "ray":
            command += ["--backend", "ray", "--actors", str(options.actors)]
            command += ["--address", options.address] if options.address else []
        line = (f"interrupted by {stop.signal_name} at step {stop.step} of "
                f"{stop.total_steps}: {stop.saved()}; continue with: {shlex.join(command)}")
    sys.stderr.write(f"lanesim: {line}\n")
    return 130
