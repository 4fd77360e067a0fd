"""Your own policy in a lanesim batch, next to SUMO's driver, on the same seeds.

What it shows: the policy interface (``name``, ``ego_driver``, ``reset(seed)``,
``act(obs, info) -> int``), naming it in a batch as ``python:<module>:<factory>``,
and the batch API (``lanesim.experiments.batch``: ``resolve`` a spec, here built as
a dict, then ``run_batch``), which writes ``episodes.csv``, ``summary.csv``,
``paired.csv`` (each agent against ``sumo`` on the same seeds), plots and a
manifest into ``--out``. Run from the repository root:

    PYTHONPATH=examples .venv/bin/python examples/own_policy_batch.py
    PYTHONPATH=examples .venv/bin/python examples/own_policy_batch.py --seeds 10 --episode-s 120

Batch workers are separate processes that import the policy's module by name,
so the module must be importable there: installed, or its folder on
``PYTHONPATH`` (hence ``PYTHONPATH=examples``; a Ray cluster needs it on every
node). The same policy from the CLI, with any spec:

    PYTHONPATH=examples .venv/bin/lanesim batch examples/batch_sweep.toml \\
        --agents python:own_policy_batch:RightLaneCruiser sumo --out runs/cruiser_sweep
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from lanesim.env import Action

#: This module's name as workers import it (its folder must be on their sys.path).
MODULE = "own_policy_batch"


class RightLaneCruiser:
    """Cruise at ``cruise_kmh`` in the rightmost free lane; pass on the left when held up.

    A factory is called with the env's observation space, so a policy can check it
    got what it reads (here the 360-ray ``sensor``; ray i points i degrees
    clockwise from the heading, readings are distance ÷ the sensor's range).
    """

    ego_driver = "agent"  # the policy's actions drive (SUMO's drivers: "sumo", ...)

    def __init__(self, observation_space, cruise_kmh: float = 110.0,
                 sensor_range_m: float = 100.0, gap_m: float = 35.0) -> None:
        if "sensor" not in getattr(observation_space, "spaces", {}):
            raise ValueError("RightLaneCruiser reads obs['sensor']: enable [observation] sensor")
        self.name = "right_lane_cruiser"  # the batch renames it to its spec
        self.cruise_mps = cruise_kmh / 3.6
        self.range_m = sensor_range_m
        self.gap_m = gap_m

    def reset(self, seed: int | None = None) -> None:
        pass  # no state between episodes; a learned policy would reset its memory here

    def act(self, obs, info: dict | None = None) -> int:
        info = info or {}
        mask = info.get("action_mask", np.ones(len(Action), dtype=np.int8))
        distance_m = obs["sensor"][-1] * self.range_m  # the newest frame of the stack
        ahead_m = distance_m[np.r_[357:360, 0:4]].min()
        left_clear = distance_m[230:310].min() > 5.0
        right_clear = (distance_m[50:130].min() > 5.0
                       and distance_m[15:50].min() > 2 * self.gap_m)
        if ahead_m < self.gap_m and mask[Action.LANE_LEFT] and left_clear:
            return int(Action.LANE_LEFT)
        if mask[Action.LANE_RIGHT] and right_clear:
            return int(Action.LANE_RIGHT)
        target_mps = info.get("target_speed_mps", self.cruise_mps)
        if target_mps < self.cruise_mps - 1.0 and mask[Action.FASTER]:
            return int(Action.FASTER)
        if target_mps > self.cruise_mps + 1.0 and mask[Action.SLOWER]:
            return int(Action.SLOWER)
        return int(Action.IDLE)


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scenario", default="highway3/dense", help="bundled name or .toml")
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1, the same for each agent")
    p.add_argument("--episode-s", type=float, default=30.0, help="episode duration (s)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    p.add_argument("--out", type=Path, default=Path("runs/own_policy"), help="report folder")
    return p.parse_args(args)


def main(options: argparse.Namespace):
    """Run the batch (resuming ``--out`` if it ran before); return its BatchResult."""
    from lanesim.core.tables import format_table
    from lanesim.experiments.batch import resolve, run_batch
    from lanesim.experiments.report import table_notes, table_rows
    from lanesim.experiments.report.paired import paired_notes, paired_table_rows

    spec = resolve(None, {
        "scenarios": [options.scenario],
        "agents": [f"python:{MODULE}:RightLaneCruiser", "sumo", "keep_lane"],
        "seeds": {"start": 0, "count": options.seeds},
        "baseline": "sumo",
        "overrides": {"episode": {"duration_s": options.episode_s}},
    }, out=options.out)
    result = run_batch(spec, workers=options.workers)
    # The tables `lanesim batch` prints: mean ± 95 % CI, then each agent paired with sumo.
    for rows, columns, notes in (
            (*table_rows(result.report.summary), table_notes(result.report.summary)),
            (*paired_table_rows(result.report.paired), paired_notes(result.report.paired))):
        print(format_table(rows, columns))
        print("\n".join(notes), end="\n\n")
    print(f"report: {result.out}")
    return result


if __name__ == "__main__":
    main(get_options())
