"""Train the bundled DQN checkpoints (the ``dqn`` and ``dqn_safe`` agents), reproducibly.

The recipes are :mod:`lanesim.agents.dqn.recipes`. ``--model dqn`` (the default): seed
7, highway3/dense, SUMO's guard on (safety ``sumo``), sensor + ego inputs, compact
network, 2 parallel envs, 150k steps; writes ``runs/bundled`` and copies the checkpoint to
``lanesim/data/checkpoints/dqn_highway3_dense.pt``.

``--model safe``: a curriculum from guarded to unguarded. It starts from the
``dqn`` weights (``--base``, by default the bundled file; the script trains it
first when the file is missing) and trains on with SUMO's guard off (safety
``none``) behind the agent's own safety layer (:mod:`lanesim.agents.shield`), n-step
returns (3), for 150k more steps; writes ``runs/bundled_safe`` and copies the
checkpoint to ``lanesim/data/checkpoints/dqn_safe_highway3_dense.pt``.

``--model safe_alone``: the ``safe`` curriculum with the safety layer also taught to the
network (``mask_loss``), so that it drives safely without the layer; one env in this
process; writes ``runs/safe_alone`` (not bundled;
``docs/results/dqn-safe-alone.md``).

``--model safe_taught``: ``safe_alone`` also taught the action a keep-left rule picks
among those the layer allows (``teacher = "keep_left"``), margin 1; writes
``runs/safe_taught`` (not bundled).

``--model group``: the ``dqn`` recipe trained on four egos driving together in one SUMO
(``--egos 4``); writes ``runs/bundled_group`` (not bundled; the many-egos results page
compares it with ``dqn``).

``--model dqn_egos``: the ``dqn`` recipe on four spread egos of one SUMO
(``--vector-env egos``, no env workers); writes ``runs/bundled_egos`` (not bundled;
``docs/results/dqn-retrain.md`` compares it with the worker-process models).

``--no-copy`` trains into ``--out`` and leaves the bundled file as it is, also at the
model's own seed (a retraining study: ``docs/results/dqn-retrain.md``).

The wall time is printed at the end. Run: ``.venv/bin/python scripts/train_bundled.py
[--model dqn|safe|safe_alone|safe_taught|group|dqn_egos]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import time
from pathlib import Path

from lanesim.agents.dqn.checkpoint import BUNDLED_CHECKPOINT, SAFE_CHECKPOINT
from lanesim.agents.dqn.recipes import GROUP, GUARDED, SAFE, SAFE_ALONE, SAFE_TAUGHT, SPREAD
from lanesim.agents.dqn.train import train

MODELS = {"dqn": (GUARDED, Path("runs/bundled"), BUNDLED_CHECKPOINT),
          "safe": (SAFE, Path("runs/bundled_safe"), SAFE_CHECKPOINT),
          "safe_alone": (SAFE_ALONE, Path("runs/safe_alone"), None),
          "safe_taught": (SAFE_TAUGHT, Path("runs/safe_taught"), None),
          "group": (GROUP, Path("runs/bundled_group"), None),
          "dqn_egos": (SPREAD, Path("runs/bundled_egos"), None)}
#: The models that start from the guarded ``dqn``'s weights (the curriculum).
FROM_GUARDED = ("safe", "safe_alone", "safe_taught")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", choices=sorted(MODELS), default="dqn")
    parser.add_argument("--out", type=Path, help="run folder (default: per model)")
    parser.add_argument("--steps", type=int, help="steps (default: the model's)")
    parser.add_argument("--base", type=Path, default=BUNDLED_CHECKPOINT,
                        help="--model safe / safe_alone / safe_taught: the guarded weights "
                        "it starts from")
    parser.add_argument("--seed", type=int, help="training seed (default: the model's, 7); "
                        "another seed trains a variant without replacing the bundled file")
    parser.add_argument("--mask-loss", type=float, help="--model safe_alone / safe_taught: "
                        "the weight of the mask loss (default: the recipe's, 1)")
    parser.add_argument("--mask-margin", type=float, help="--model safe_alone / safe_taught: "
                        "its margin (default: the recipe's)")
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--no-copy", action="store_true",
                        help="leave the bundled checkpoint file as it is (a retraining study)")
    args = parser.parse_args()
    cfg, out, bundled = MODELS[args.model]
    cfg = dataclasses.replace(cfg, total_steps=args.steps or cfg.total_steps,
                              seed=cfg.seed if args.seed is None else args.seed)
    for key in ("mask_loss", "mask_margin"):  # a variant of the recipe's teaching
        if getattr(args, key) is not None:
            cfg = dataclasses.replace(cfg, **{key: getattr(args, key)})
    if cfg != dataclasses.replace(MODELS[args.model][0], total_steps=cfg.total_steps) \
            or args.no_copy:
        bundled = None  # a variant (another seed, another mask loss): the bundled file stays
    started = time.perf_counter()
    init_from = None
    if args.model in FROM_GUARDED and not args.resume:
        if not args.base.exists():  # the curriculum's first stage
            print(f"{args.base} is missing: training the guarded model first")
            base_ckpt = train(GUARDED, Path("runs/bundled"), quiet=True)
            args.base.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(base_ckpt, args.base)
        init_from = str(args.base)
    ckpt = train(cfg, args.out or out, resume=args.resume, init_from=init_from, quiet=True)
    minutes = (time.perf_counter() - started) / 60
    if bundled is None:
        print(f"checkpoint: {ckpt}, {minutes:.0f} min")
        return
    bundled.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ckpt, bundled)
    size_mb = bundled.stat().st_size / 1e6
    print(f"bundled checkpoint: {bundled} ({size_mb:.1f} MB), {minutes:.0f} min")


if __name__ == "__main__":
    main()
