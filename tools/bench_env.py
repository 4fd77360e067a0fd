"""Environment speed on highway3/dense: decisions per second and where the time goes.

Two tables. First, end-to-end decisions per second of ``HighwayEnv`` with
image+sensor, sensor only and image only (an IDLE/FASTER policy; resets
excluded), next to the floor: SUMO's bare ``simulationStep`` for the same
simulated time. Second, a per-part breakdown in microseconds per decision,
timing each part of one decision separately on the same traffic: SUMO stepping
(with the per-step collision/teleport checks), reading the subscriptions, the
render (full frame + 80×80 grayscale), the 360-ray sensor, the KPI update and
lane detection on the full frame (run only when ``[observation] lane_detection``
is on, so it is listed apart).
Medians over repeats. Run: ``.venv/bin/python tools/bench_env.py``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from lanesim.actions import Action
from lanesim.env import HighwayEnv
from lanesim.kpi import KpiTracker
from lanesim.lanes import BirdsEyeConfig, BirdsEyeDetector
from lanesim.render import observation_image

MODES = {
    "image+sensor": {"image": True, "sensor": True, "ego": True},
    "sensor only": {"image": False, "sensor": True, "ego": True},
    "image only": {"image": True, "sensor": False, "ego": True},
}


def decisions_per_s(parts: dict, decisions: int, seed: int) -> float:
    env = HighwayEnv("highway3/dense", overrides={"observation": parts,
                                                  "episode": {"duration_s": 3600.0}})
    try:
        env.reset(seed=seed)
        busy = 0.0
        for k in range(decisions):
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(Action.FASTER if k % 4 == 0
                                                      else Action.IDLE)
            busy += time.perf_counter() - t0
            if terminated or truncated:  # the end of the road: resets are not timed
                env.reset(seed=seed + 1000 + k)
        return decisions / busy
    finally:
        env.close()


def breakdown(decisions: int, seed: int) -> dict[str, float]:
    """µs per decision for each part, timed one at a time on the same episode."""
    env = HighwayEnv("highway3/dense", ego_driver="sumo",
                     overrides={"episode": {"duration_s": 3600.0}})
    parts: dict[str, list[float]] = {k: [] for k in
                                     ("sumo steps", "subscription read", "render", "sensor", "kpi",
                                      "lane detection")}
    bare: list[float] = []
    try:
        env.reset(seed=seed)
        sim, steps = env._sim, env.scenario.steps_per_decision
        kpi = KpiTracker(env.network, env.route)
        kpi.start(env._snap)
        detector = BirdsEyeDetector(BirdsEyeConfig())
        for _ in range(decisions):
            t0 = time.perf_counter()
            sim.advance(steps)  # includes one subscription read at the end
            t1 = time.perf_counter()
            snap = sim.snapshot([], False, False)
            t2 = time.perf_counter()
            if snap.ego is None or snap.ego.road_id == env.route[-1]:
                break  # the last kilometre: enough samples, and the ego may arrive
            frame = env.renderer.render(snap.ego, snap.neighbours)
            observation_image(frame, 80)
            t3 = time.perf_counter()
            env.sensor.read(snap.ego, snap.neighbours)
            t4 = time.perf_counter()
            kpi.update(snap)
            t5 = time.perf_counter()
            detector.detect(frame)
            parts["lane detection"].append(time.perf_counter() - t5)
            parts["sumo steps"].append((t1 - t0) - (t2 - t1))
            parts["subscription read"].append(t2 - t1)
            parts["render"].append(t3 - t2)
            parts["sensor"].append(t4 - t3)
            parts["kpi"].append(t5 - t4)
        for _ in range(decisions // 4):
            t0 = time.perf_counter()
            for _ in range(steps):
                sim.api.simulationStep()
            bare.append(time.perf_counter() - t0)
        vehicles = len(sim.api.vehicle.getIDList())
        neighbours = len(snap.neighbours)
    finally:
        env.close()
    out = {k: statistics.median(v) * 1e6 for k, v in parts.items()}
    out["bare simulationStep × 5"] = statistics.median(bare) * 1e6
    out["_vehicles"], out["_neighbours"] = vehicles, neighbours
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--decisions", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"highway3/dense, {args.decisions} decisions of 0.5 s (5 SUMO steps) per run, "
          f"median of {args.repeats}; {platform.machine()}, Python {platform.python_version()}")
    rates = {m: statistics.median(decisions_per_s(p, args.decisions, s)
                                  for s in range(args.repeats)) for m, p in MODES.items()}
    runs = [breakdown(args.decisions, s) for s in range(args.repeats)]
    parts = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    floor = 1e6 / parts["bare simulationStep × 5"]
    print()
    print(f"{'observation':14s} {'decisions/s':>12s} {'vs SUMO floor':>14s}")
    for mode, rate in rates.items():
        print(f"{mode:14s} {rate:12.0f} {rate / floor:13.0%}")
    print(f"{'SUMO floor':14s} {floor:12.0f} {'100%':>14s}   (bare simulationStep, same time)")
    print()
    print(f"per decision (µs), ~{parts['_vehicles']:.0f} vehicles on the road, "
          f"~{parts['_neighbours']:.0f} within 100 m of the ego")
    sim_us = parts["sumo steps"]
    for name in ("sumo steps", "subscription read", "render", "sensor", "kpi",
                 "lane detection", "bare simulationStep × 5"):
        print(f"  {name:26s} {parts[name]:9.0f}")
    obs_us = parts["subscription read"] + parts["render"] + parts["sensor"] + parts["kpi"]
    print(f"  {'observation work':26s} {obs_us:9.0f}   = {obs_us / sim_us:.0%} of SUMO stepping")


if __name__ == "__main__":
    main()
