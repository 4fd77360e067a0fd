"""Environment speed: decisions per second, resets included, and where the time goes.

Four tables (``--tables env lengths breakdown``: 1 and 2, 3, 4), each measured
side by side in one run (medians of ``--repeats``):

1. ``lanesim/Highway-v0`` (``highway3/dense``) with random actions, resets
   included, for the reference settings (0.1 s SUMO steps, the whole road, the
   warm-up simulated at every reset: the env as it was) and the settings the
   scenario ships with (and, if they differ, with the traffic window on), with
   image + sensor and sensor only; plus the median reset time.
2. The same in simulated seconds per wall second next to highway-env's
   ``highway-fast-v0`` with its grayscale 84×84×4 observation (installed by
   the ``bench`` extra; skipped with a note when it is missing).
3. Cost against road length: highway3-like roads of 2, 6 and 12 km (built with
   ``lanesim net new``) at the same density, road filled by the warm-up, whole
   road against the traffic window, with each one's median reset (a reset loads
   the whole road's warmed-up state); also plotted to ``--plot``.
4. A per-part breakdown (µs per decision) of the shipped settings: SUMO
   stepping, the window's upkeep, the observation image, the sensor, the KPIs,
   and the rest (actions, reward, Python).

Warmed-up states are built before timing starts (``env.warm()``), as they are
after the first run on any machine, and so are the road's observation-image tiles
(``draw_road_tiles``), as a long run has them after its first pass over the road;
``--cold`` leaves the tiles to the timed steps (about 5 ms each the first time an
ego's view reaches one, ~40 on highway3's 6 km). Run:
``.venv/bin/python benchmarks/bench_env.py`` (``--tables lengths`` measures table 3
alone).
"""

from __future__ import annotations

import argparse
import contextlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from lanesim.core.atomic import atomic_path
from lanesim.core.scenario import load_scenario, merge_overrides
from lanesim.env import LanesimEnv
from lanesim.env.kpi import KpiTracker
from lanesim.observe.render import BirdsEyeRenderer
from lanesim.observe.sensor import RaySensor
from lanesim.sim.sumo import Simulation
from lanesim.sim.window import TrafficWindow

SCENARIO = "highway3/dense"
REFERENCE = {"episode": {"reference": True}}
PARTS = {"image+sensor": {"image": True, "sensor": True, "ego": True},
         "sensor only": {"image": False, "sensor": True, "ego": True},
         # highway-env's observation types, each alone with the ego vector
         "kinematics": {"image": False, "sensor": False, "ego": True, "kinematics": True},
         "occ. grid": {"image": False, "sensor": False, "ego": True, "occupancy_grid": True},
         "ttc": {"image": False, "sensor": False, "ego": True, "time_to_collision": True}}
WINDOW = {"behind_m": 300.0, "ahead_m": 600.0}
TABLES = ("env", "lengths", "breakdown")  # tables 1 and 2, table 3, table 4
#: ``--cold``: the road's image tiles are drawn inside the timed steps.
COLD = False


def run_env(scenario: str, overrides: dict, decisions: int, seed: int) -> dict:
    """Random actions for ``decisions`` decisions, resets included (timed)."""
    env = LanesimEnv(scenario, overrides=overrides)
    rng = np.random.default_rng(seed)
    resets = []
    try:
        if env.scenario.reset_mode == "warm_state":
            env.warm()
        if not COLD and env.views.image_renderer is not None:
            env.views.image_renderer.draw_road_tiles()
        start = time.perf_counter()
        t0 = time.perf_counter()
        env.reset(seed=seed)
        resets.append(time.perf_counter() - t0)
        episode = 0
        for _ in range(decisions):
            _, _, terminated, truncated, _ = env.step(int(rng.integers(0, 5)))
            if terminated or truncated:
                episode += 1
                t0 = time.perf_counter()
                env.reset(seed=seed * 1000 + episode)
                resets.append(time.perf_counter() - t0)
        wall = time.perf_counter() - start
        step_s = env.scenario.episode.decision_interval_s
    finally:
        env.close()
    return {"decisions_per_s": decisions / wall, "sim_s_per_s": decisions * step_s / wall,
            "reset_ms": statistics.median(resets) * 1e3}


def median_of(repeats: int, fn, *args) -> dict:
    runs = [fn(*args, seed) for seed in range(repeats)]
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def highway_env_rate(decisions: int, seed: int) -> dict | None:
    try:
        import gymnasium as gym
        import highway_env
    except ImportError:
        return None
    gym.register_envs(highway_env)
    env = gym.make("highway-fast-v0", config={"observation": {
        "type": "GrayscaleObservation", "observation_shape": (84, 84), "stack_size": 4,
        "weights": [0.2989, 0.5870, 0.1140], "scaling": 1.75}})
    rng = np.random.default_rng(seed)
    policy_hz = env.unwrapped.config["policy_frequency"]
    try:
        start = time.perf_counter()
        env.reset(seed=seed)
        episode = 0
        for _ in range(decisions):
            _, _, terminated, truncated, _ = env.step(int(rng.integers(0, 5)))
            if terminated or truncated:
                episode += 1
                env.reset(seed=seed * 1000 + episode)
        wall = time.perf_counter() - start
    finally:
        env.close()
    return {"decisions_per_s": decisions / wall, "sim_s_per_s": decisions / policy_hz / wall}


def road_scenarios(folder: Path, lengths_km: list[float]) -> dict[float, Path]:
    """highway3/dense's traffic on new straight 3-lane roads, warmed up until full."""
    base = load_scenario(SCENARIO)
    types = "\n".join(
        "[[traffic.vehicle_types]]\n" + "\n".join(
            f"{k} = {v!r}" if isinstance(v, str) else f"{k} = {v}"
            for k, v in vars(t).items()) for t in base.traffic.vehicle_types)
    out = {}
    for km in lengths_km:
        road = folder / f"road{km:g}km"
        subprocess.run([sys.executable, "-m", "lanesim", "net", "new", "highway",
                        "--length-m", f"{km * 1000:g}", "--lanes", "3", "--out", str(road)],
                       check=True, capture_output=True)
        net = next(road.glob("*.net.xml"))
        path = folder / f"road{km:g}km.toml"
        # The warm-up fills the road: ~20 m/s for the slowest traffic, plus a margin.
        path.write_text(f'[network]\npath = "{net}"\n\n[traffic]\n'
                        f"density_veh_h_lane = {base.traffic.density_veh_h_lane}\n"
                        f"warmup_s = {km * 1000 / 20 + 60:g}\n\n{types}\n")
        out[km] = path
    return out


@contextlib.contextmanager
def timing(table: dict[str, list[float]]):
    """Time a few classes' methods for the breakdown (class-level, undone after)."""
    targets = {"SUMO stepping": (Simulation, "advance"),
               "window upkeep": (TrafficWindow, "maintain"),
               "observation image": (BirdsEyeRenderer, "render"),
               "sensor": (RaySensor, "read"), "KPIs": (KpiTracker, "update")}
    saved = []
    for name, (cls, attr) in targets.items():
        original = getattr(cls, attr)

        def wrapped(*args, _original=original, _name=name, **kwargs):
            t0 = time.perf_counter()
            try:
                return _original(*args, **kwargs)
            finally:
                table[_name].append(time.perf_counter() - t0)

        saved.append((cls, attr, original))
        setattr(cls, attr, wrapped)
    try:
        yield
    finally:
        for cls, attr, original in saved:
            setattr(cls, attr, original)


def breakdown(overrides: dict, decisions: int, seed: int) -> dict[str, float]:
    env = LanesimEnv(SCENARIO, overrides=overrides)
    parts: dict[str, list[float]] = defaultdict(list)
    rng = np.random.default_rng(seed)
    try:
        if env.scenario.reset_mode == "warm_state":
            env.warm()
        if not COLD and env.views.image_renderer is not None:
            env.views.image_renderer.draw_road_tiles()
        env.reset(seed=seed)
        steps = []
        with timing(parts):
            for _ in range(decisions):
                t0 = time.perf_counter()
                _, _, terminated, truncated, _ = env.step(int(rng.integers(0, 5)))
                steps.append(time.perf_counter() - t0)
                if terminated or truncated:
                    break
            n = len(steps)
    finally:
        env.close()
    out = {k: sum(v) / n * 1e6 for k, v in parts.items()}
    out["whole decision"] = sum(steps) / n * 1e6
    out["rest (actions, reward, Python)"] = out["whole decision"] - sum(
        v for k, v in out.items() if k != "whole decision")
    return out


def plot(lengths: list[float], rates: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=120)
    for label, values in rates.items():
        ax.plot(lengths, values, marker="o", label=label)
    ax.set_xlabel("road length (km), same density")
    ax.set_ylabel("decisions / s (image + sensor)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("lanesim env cost against road length")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--decisions", type=int, default=1500,
                        help="decisions per run (about six 120 s episodes)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--lengths-km", type=float, nargs="+", default=[2.0, 6.0, 12.0])
    parser.add_argument("--plot", type=Path, default=Path("runs/bench/env_vs_road_length.png"))
    parser.add_argument("--tables", nargs="+", choices=TABLES, default=list(TABLES),
                        help="which tables to measure (default: all)")
    parser.add_argument("--cold", action="store_true",
                        help="draw the road's image tiles inside the timed steps")
    args = parser.parse_args()
    global COLD
    COLD = args.cold
    shipped = load_scenario(SCENARIO)
    configs = {"reference (0.1 s, whole road, warm-up)": REFERENCE, "as shipped": {}}
    if shipped.window is None:
        configs["shipped + window 300/600 m"] = {"traffic": {"window": WINDOW}}
    else:
        configs["shipped, whole road"] = {"traffic": {"window": {"behind_m": 0,
                                                                 "ahead_m": 0}}}
    print(f"{SCENARIO} as shipped: step {shipped.step_length_s:g} s, reset "
          f"{shipped.reset_mode}, window {shipped.window}; random actions, resets included, "
          f"{args.decisions} decisions per run, median of {args.repeats}, road tiles "
          f"{'drawn in the timed steps (--cold)' if COLD else 'drawn before timing'}; "
          f"{platform.machine()}, Python {platform.python_version()}")

    if "env" in args.tables:
        env_tables(configs, args)
    if "lengths" in args.tables:
        length_table(shipped.step_length_s, args)
    if "breakdown" in args.tables:
        print("\nper decision (µs), as shipped, image+sensor")
        runs = [breakdown({}, args.decisions // 3, s) for s in range(args.repeats)]
        for name in runs[0]:
            print(f"  {name:32s} {statistics.median(r.get(name, 0.0) for r in runs):9.0f}")


def env_tables(configs: dict[str, dict], args: argparse.Namespace) -> None:
    print(f"\n{'settings':40s} {'observation':13s} {'decisions/s':>12s} {'sim s/s':>8s} "
          f"{'reset ms':>9s}")
    results = {}
    for label, config in configs.items():
        for parts, obs in PARTS.items():
            r = median_of(args.repeats, run_env, SCENARIO,
                          merge_overrides(config, {"observation": obs}), args.decisions)
            results[label, parts] = r
            print(f"{label:40s} {parts:13s} {r['decisions_per_s']:12.0f} "
                  f"{r['sim_s_per_s']:8.0f} {r['reset_ms']:9.1f}")

    he = [highway_env_rate(args.decisions // 3, s) for s in range(args.repeats)]
    print()
    if he[0] is None:
        print("highway-env is not installed (pip install -e '.[bench]'): no comparison")
    else:
        he_rate = statistics.median(r["sim_s_per_s"] for r in he)
        print(f"highway-fast-v0 (grayscale 84x84x4, 1 decision/s): "
              f"{statistics.median(r['decisions_per_s'] for r in he):.0f} decisions/s = "
              f"{he_rate:.0f} simulated s per s")
        for (label, parts), r in results.items():
            if parts == "image+sensor":
                print(f"  {label:40s} {r['sim_s_per_s'] / he_rate:6.1f}x highway-fast-v0")


def length_table(step_length_s: float, args: argparse.Namespace) -> None:
    print(f"\ncost against road length (image+sensor, {SCENARIO}'s traffic, road filled)")
    print(f"{'road km':>8s} {'whole road':>11s} {'window':>8s}   decisions/s"
          f"{'reset ms, whole / window':>30s}")
    with tempfile.TemporaryDirectory() as tmp:
        roads = road_scenarios(Path(tmp), args.lengths_km)
        fast = {"episode": {"step_length_s": step_length_s, "reset": "warm_state",
                            "warm_states": 4}}
        rates: dict[str, list[float]] = {"whole road": [], "window 300/600 m": []}
        for km, path in roads.items():
            whole = median_of(args.repeats, run_env, str(path), fast, args.decisions)
            windowed = median_of(args.repeats, run_env, str(path),
                                 merge_overrides(fast, {"traffic": {"window": WINDOW}}),
                                 args.decisions)
            rates["whole road"].append(whole["decisions_per_s"])
            rates["window 300/600 m"].append(windowed["decisions_per_s"])
            print(f"{km:8g} {whole['decisions_per_s']:11.0f} {windowed['decisions_per_s']:8.0f}"
                  f"{whole['reset_ms']:24.1f} / {windowed['reset_ms']:.1f}")
    w = rates["window 300/600 m"]
    print(f"window: {args.lengths_km[-1]:g} km at {w[-1] / w[0]:.0%} of {args.lengths_km[0]:g} km")
    plot(args.lengths_km, rates, args.plot)
    print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
