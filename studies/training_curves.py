"""Training curves of several DQN runs side by side, from each run's ``training.csv``.

Two panels against env steps: the training episodes' mean speed and the share of them
that end in a collision (each a rolling mean over 25 episodes; exploring, as trained:
behind the safety layer where the run had one). One line per run, labelled by its folder
name. Used for ``docs/images/dqn_safe_taught_curves.png``::

    .venv/bin/python studies/training_curves.py runs/safe_taught/s7 runs/safe_taught/s8 \\
        runs/safe_taught/s9 runs/safe_taught/m1_s8 --out docs/images/dqn_safe_taught_curves.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def plot(runs: list[Path], out: Path, title: str, window: int = 25) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (speed_ax, crash_ax) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=120)
    for run in runs:
        rows = pd.read_csv(run / "training.csv")
        rows = rows[rows["phase"] != "test"]
        roll = dict(window=window, min_periods=5)
        speed_ax.plot(rows["step"], rows["avg_speed_kmh"].rolling(**roll).mean(), lw=1.0,
                      label=run.name)
        crashed = (rows["collisions"] > 0).astype(float)
        crash_ax.plot(rows["step"], 100 * crashed.rolling(**roll).mean(), lw=1.0,
                      label=run.name)
    speed_ax.set_ylabel(f"episode mean speed, km/h (last {window} episodes)")
    crash_ax.set_ylabel(f"episodes with a collision, % (last {window})")
    return save_figure(fig, (speed_ax, crash_ax), title, out, legend="best")


def save_figure(fig, axes, title: str, out: Path, legend: str) -> Path:
    """Env steps on every x axis, a grid and a legend (at ``legend``) on each, the
    title; writes ``out`` and closes the figure."""
    import matplotlib.pyplot as plt

    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        ax.legend(loc=legend)
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    print(f"wrote {out}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (with training.csv)")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--title", default="DQN training episodes (exploring, as trained)")
    args = parser.parse_args()
    plot(args.runs, args.out, args.title)


if __name__ == "__main__":
    main()
