"""The DQN's parts, one at a time, across training seeds: train, then compare paired.

The variants are :data:`lanesim.agents.dqn.recipes.ABLATION` (the guarded recipe with
one env in this process, and that base with prioritised replay, 3-step returns, the
kinematics table as a set fused with the sensor branch, or four times the steps). Each
is trained with every ``--seeds`` training seed; ``--jobs`` trainings run at once (one
core each). A finished training (its ``done.json``) is not trained again.

Then ``lanesim batch studies/specs/dqn_ablation.toml`` drives every model, ``sumo`` and
``keep_lane`` on the same 200 held-out seeds, and ``summary`` prints the tables of
``docs/results/dqn-ablation.md``: each model ÷ ``sumo`` and each variant ÷ the base of
the same training seed, paired per held-out seed (95 % t interval), and across training
seeds (the mean of the per-seed ratios, 95 % t interval over the training seeds)::

    .venv/bin/python studies/dqn_ablation.py train --jobs 2 --variants base per nstep3 deepset
    .venv/bin/python studies/dqn_ablation.py train --jobs 1 --variants long --seeds 7
    .venv/bin/lanesim batch studies/specs/dqn_ablation.toml --workers 2
    .venv/bin/python studies/dqn_ablation.py summary
    .venv/bin/python studies/dqn_ablation.py curves    # docs/images/dqn_ablation_curves.png
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path

import numpy as np
import pandas as pd
from training_curves import save_figure  # studies/, on the path when run as a script

from lanesim.agents.dqn.recipes import ABLATION
from lanesim.experiments.report.stats import mean_interval

SEEDS = (7, 8, 9)
OUT = Path("runs/ablation")


def model_dir(out: Path, variant: str, seed: int) -> Path:
    return out / variant / f"seed{seed}"


def _train_one(job: tuple[str, int, Path]) -> tuple[str, int, float, int]:
    """Train one variant with one seed (in a worker process); (variant, seed, s, steps)."""
    import dataclasses

    import torch

    from lanesim.agents.dqn.train import train

    torch.set_num_threads(1)
    variant, seed, out = job
    cfg = dataclasses.replace(ABLATION[variant], seed=seed)
    folder = model_dir(out, variant, seed)
    started = time.perf_counter()
    train(cfg, folder, quiet=True)
    seconds = time.perf_counter() - started
    (folder / "done.json").write_text(json.dumps(
        {"variant": variant, "seed": seed, "wall_s": round(seconds, 1),
         "total_steps": cfg.total_steps}) + "\n")
    return variant, seed, seconds, cfg.total_steps


def train_all(variants: list[str], seeds: list[int], jobs: int, out: Path) -> None:
    todo = [(v, k, out) for v in variants for k in seeds
            if not (model_dir(out, v, k) / "done.json").exists()]
    print(f"{len(todo)} trainings to run, {jobs} at a time")
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(jobs, maxtasksperchild=1) as pool:
        for variant, seed, seconds, steps in pool.imap_unordered(_train_one, todo):
            print(f"{variant} seed {seed}: {steps:,} steps in {seconds / 60:.1f} min "
                  f"({steps / seconds:.0f} env steps/s)", flush=True)


def _t_interval(values: np.ndarray) -> tuple[float, float, float]:
    """Mean and its 95 % Student-t interval."""
    return mean_interval([float(v) for v in values])


def _fmt(interval: tuple[float, float, float]) -> str:
    mean, low, high = interval
    return f"{mean:.3f} ({low:.3f}–{high:.3f})"


def summary(eval_dir: Path, out: Path, variants: list[str], seeds: list[int]) -> None:
    rows = pd.read_csv(eval_dir / "episodes.csv")
    speed = rows.pivot_table(index="seed", columns="agent", values="avg_speed_kmh")
    crashes = (rows["collisions"] > 0).groupby(rows["agent"]).sum()
    name = {f"dqn:{model_dir(out, v, k) / 'checkpoint.pt'}": (v, k)
            for v in variants for k in seeds}
    wall = {}
    for v in variants:
        for k in seeds:
            done = model_dir(out, v, k) / "done.json"
            if done.exists():
                wall[(v, k)] = json.loads(done.read_text())["wall_s"]
    print(f"{len(speed)} held-out seeds\n")
    print("| variant | training seed | ÷ `sumo`, paired | ÷ base (same training seed), "
          "paired | collision episodes | training wall time |")
    print("|---|---:|---:|---:|---:|---:|")
    by_variant: dict[str, list[float]] = {}
    for agent, (v, k) in name.items():
        if agent not in speed:
            continue
        base = f"dqn:{model_dir(out, 'base', k) / 'checkpoint.pt'}"
        to_sumo = _t_interval((speed[agent] / speed["sumo"]).dropna().to_numpy())
        to_base = (_t_interval((speed[agent] / speed[base]).dropna().to_numpy())
                   if v != "base" and base in speed else None)
        by_variant.setdefault(v, []).append(to_sumo[0])
        minutes = f"{wall[(v, k)] / 60:.1f} min" if (v, k) in wall else "–"
        print(f"| {v} | {k} | {_fmt(to_sumo)} | {_fmt(to_base) if to_base else '–'} | "
              f"{int(crashes[agent])}/{int(speed[agent].notna().sum())} | {minutes} |")
    print("\n| variant | ÷ `sumo` across training seeds (95 % t) | ÷ base across training "
          "seeds (95 % t) | seeds |")
    print("|---|---:|---:|---:|")
    base_ratios = np.array(by_variant.get("base", []))
    for v, ratios in by_variant.items():
        ratios = np.array(ratios)
        gain = (_fmt(_t_interval(ratios / base_ratios))
                if v != "base" and len(ratios) == len(base_ratios) else "–")
        print(f"| {v} | {_fmt(_t_interval(ratios))} | {gain} | {len(ratios)} |")
    if "keep_lane" in speed:
        print(f"\n`keep_lane` ÷ `sumo`: "
              f"{_fmt(_t_interval((speed['keep_lane'] / speed['sumo']).to_numpy()))}")


def curves(out: Path, variants: list[str], seeds: list[int], path: Path) -> Path:
    """Training curves: each training's episode speed (mean of the last 25 episodes)
    against env steps, a colour per variant, a line per training seed; the 150k-step
    variants on the left, ``long`` with the base at the same seed on the right."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=120,
                             gridspec_kw={"width_ratios": [1, 1.4]})
    colours = dict(zip(ABLATION, plt.rcParams["axes.prop_cycle"].by_key()["color"],
                       strict=False))

    def draw(ax, v: str, k: int, label: str | None) -> None:
        csv = model_dir(out, v, k) / "training.csv"
        if not csv.exists():
            return
        rows = pd.read_csv(csv)
        rows = rows[rows["phase"] != "test"]
        smooth = rows["avg_speed_kmh"].rolling(25, min_periods=5).mean()
        ax.plot(rows["step"], smooth, color=colours[v], lw=1.0, alpha=0.85, label=label)

    for v in variants:
        if v != "long":
            for j, k in enumerate(seeds):
                draw(axes[0], v, k, v if j == 0 else None)
    for v in ("base", "long"):
        if v in variants:
            draw(axes[1], v, seeds[0], f"{v}, seed {seeds[0]}")
    axes[0].set_title("150,000 steps: a line per training seed")
    axes[1].set_title("four times the steps")
    axes[0].set_ylabel("episode mean speed, km/h\n(mean of the last 25 training episodes)")
    return save_figure(fig, axes, "DQN ablation on highway3/dense: training episodes "
                       "(exploring)", path, legend="lower right")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("train", "summary", "curves"))
    parser.add_argument("--variants", nargs="+", default=list(ABLATION),
                        choices=list(ABLATION))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--eval", type=Path, default=OUT / "eval")
    parser.add_argument("--plot", type=Path, default=Path("docs/images/dqn_ablation_curves.png"))
    args = parser.parse_args()
    if args.what == "train":
        train_all(args.variants, args.seeds, args.jobs, args.out)
    elif args.what == "curves":
        curves(args.out, args.variants, args.seeds, args.plot)
    else:
        summary(args.eval, args.out, args.variants, args.seeds)


if __name__ == "__main__":
    main()
