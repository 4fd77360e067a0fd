"""Lane detection accuracy and speed on every bundled road, clean and augmented.

For each bundled scenario SUMO's own driver drives (lane changes included) and
every decision's 320×320 bird's-eye frame is detected and scored against the
network's true lanes (TuSimple-style, :mod:`lanesim.observe.lanes.score`): accuracy,
false-positive and false-negative rates at 0.5 m and at TuSimple's 20 px @ 1280
(5 px = 1.56 m here), ego-lane-index accuracy and mean ego offset error. The
same episodes are scored on clean frames and on augmented ones (preset
``all``: worn paint, sensor noise, brightness, shadows, occluding vehicles).
Speed is timed apart from the simulation: the frames are kept and detected
again in a loop, best of three passes, as process CPU time and wall time per
frame. The frames are synthetic — rendered from the road's own geometry — so
these numbers are not comparable to results on real camera images (CLRNet's
~96.9 % TuSimple accuracy is the reference there). Run:
``.venv/bin/python benchmarks/bench_lanes.py [--frames 300] [--markdown]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Sequence

import cv2
import numpy as np

from lanesim.core.tables import format_table
from lanesim.experiments.frames import scenario_frames
from lanesim.observe.lanes.birdseye import BirdsEyeDetector
from lanesim.observe.lanes.score import summarise

SCENARIOS = ["highway3/dense", "highway4_curved/default", "onramp/default", "lanedrop/default"]
CONDITIONS = {"clean": "none", "augmented": "all"}
COLUMNS = ["road", "frames", "frames_kind", "accuracy", "fp", "fn", "accuracy_20px",
           "ego_lane", "offset_err_m", "cpu_ms", "wall_ms"]


def get_options(args: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="decisions per road and kind")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenarios", nargs="+", default=SCENARIOS)
    parser.add_argument("--markdown", action="store_true", help="also print a Markdown table")
    return parser.parse_args(args)


def time_detection(frames: list[np.ndarray], repeats: int = 3) -> tuple[float, float]:
    """(CPU ms, wall ms) per frame: best of ``repeats`` passes over the frames."""
    detector = BirdsEyeDetector()
    detector.detect(frames[0])  # warm-up: caches, first-call costs
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for frame in frames:
            detector.detect(frame)
        cpu.append((time.process_time() - c0) / len(frames) * 1000)
        wall.append((time.perf_counter() - w0) / len(frames) * 1000)
    return min(cpu), min(wall)


def bench(scenario: str, kind: str, frames: int, seed: int) -> dict:
    scores, kept = [], []
    for item in scenario_frames(scenario, frames, "sumo", seed, CONDITIONS[kind]):
        scores.append(item.monitor.score)
        kept.append(item.frame)
    s = summarise(scores)
    cpu_ms, wall_ms = time_detection(kept)
    return {"road": scenario.split("/")[0], "frames": s.frames, "frames_kind": kind,
            "accuracy": s.accuracy, "fp": s.fp_rate, "fn": s.fn_rate,
            "accuracy_20px": s.accuracy_tusimple, "ego_lane": s.ego_lane_accuracy,
            "offset_err_m": s.offset_error_m, "cpu_ms": cpu_ms, "wall_ms": wall_ms}


def markdown(rows: list[dict]) -> str:
    head = ("| road | frames | accuracy | FP | FN | accuracy @ 20 px | ego lane index | "
            "offset error (m) | ms/frame (CPU) | ms/frame (wall) |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['road']} | {r['frames_kind']} | {r['accuracy']:.1%} | {r['fp']:.1%} | "
            f"{r['fn']:.1%} | {r['accuracy_20px']:.1%} | {r['ego_lane']:.1%} | "
            f"{r['offset_err_m']:.3f} | {r['cpu_ms']:.2f} | {r['wall_ms']:.2f} |")
    return "\n".join(lines)


def main(options: argparse.Namespace) -> int:
    rows = []
    for scenario in options.scenarios:
        for kind in CONDITIONS:
            rows.append(bench(scenario, kind, options.frames, options.seed))
            print(f"{scenario} {kind}: done", flush=True)
    print(f"\n{options.frames} decisions per road, SUMO driving, seed {options.seed}; "
          f"tolerance 0.5 m; {platform.machine()}, {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.1f}; Python {platform.python_version()}, OpenCV "
          f"{cv2.__version__} ({cv2.getNumThreads()} threads)")
    print(format_table(rows, COLUMNS, floats="{:.3f}"))
    if options.markdown:
        print()
        print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(get_options()))
