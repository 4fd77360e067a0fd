"""Raw SUMO speed on highway3/dense: libsumo vs TraCI, same seed.

Prints a table of median steps per second over several repeats: bare
``simulationStep`` calls, and lanesim's ``Simulation.advance`` (which also
checks collisions, teleports and arrival each step and reads the ego's
subscriptions once per decision of 5 steps). Run: ``.venv/bin/python benchmarks/bench_sim.py``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import tempfile
import time
from pathlib import Path

from lanesim.core.scenario import load_scenario
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import Simulation, SumoConfig, sumo_version
from lanesim.sim.traffic import EGO_TYPE_ID, ego_route, write_route_file


def measure(backend: str, config: SumoConfig, route, warmup_steps: int, steps: int) -> dict:
    with Simulation(backend=backend) as sim:
        sim.start(config)
        sim.advance(warmup_steps)
        sim.add_ego("ego", route, EGO_TYPE_ID, 1, 100.0)
        sim.set_control("sumo_driver")
        vehicles = len(sim.api.vehicle.getIDList())
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.api.simulationStep()
        bare = steps / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        for _ in range(steps // 5):
            sim.advance(5)
        lanesim_rate = (steps // 5 * 5) / (time.perf_counter() - t0)
    return {"bare": bare, "advance": lanesim_rate, "vehicles": vehicles}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="highway3/dense")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sc = load_scenario(args.scenario)
    net = RoadNetwork(sc.network_file)
    with tempfile.TemporaryDirectory() as tmp:
        rou = write_route_file(sc, net, Path(tmp))
        config = SumoConfig(sc.network_file, (rou,), seed=1,
                            step_length_s=sc.episode.step_length_s)
        warmup = round(sc.traffic.warmup_s / sc.episode.step_length_s)
        results = {b: [measure(b, config, ego_route(sc, net), warmup, args.steps)
                       for _ in range(args.repeats)] for b in ("libsumo", "traci")}
    med = {b: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
           for b, rs in results.items()}
    print(f"SUMO {sumo_version()}, {args.scenario}, {args.steps} steps of "
          f"{sc.episode.step_length_s:g} s after a {sc.traffic.warmup_s:g} s warm-up, "
          f"median of {args.repeats}; {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}")
    print(f"{'backend':8s} {'vehicles':>8s} {'bare steps/s':>13s} {'advance steps/s':>16s}")
    for b in ("libsumo", "traci"):
        m = med[b]
        print(f"{b:8s} {m['vehicles']:8.0f} {m['bare']:13.0f} {m['advance']:16.0f}")
    print(f"{'ratio':8s} {'':8s} {med['libsumo']['bare'] / med['traci']['bare']:12.2f}x "
          f"{med['libsumo']['advance'] / med['traci']['advance']:15.2f}x")


if __name__ == "__main__":
    main()
