"""The floor under K egos in one SUMO: bare libsumo stepping the same vehicles.

``benchmarks/bench_egos.py`` times the vector env (K spread egos, a traffic window
each, highway3/dense traffic on its 22 km road). This benchmark says how much of a
decision SUMO alone costs, with no lanesim code around it, so that a throughput
target can be set against what the design could reach at best:

1. the vector env runs ``--warm-steps`` untimed steps (its road tiles drawn, its
   windows filled), then ``--steps`` timed steps: **env**, decisions/s;
2. during ``--steps`` more steps SUMO's state is saved every ``--every`` steps
   (``simulation.saveState``: the egos, their windows' vehicles, the put-backs waiting
   to enter);
3. each saved state is loaded into bare libsumo with the env's own SUMO options and
   stepped 5 steps untimed and ``--replay-steps`` timed, twice: **bare** (nothing but
   ``simulationStep``) and **+ subscriptions** (each ego's variable subscription and
   its context subscription of the neighbour variables, at the env's range, as
   lanesim sets them; their results are read each step), and **+ subscriptions + 8 MiB**
   (the same, with 8 MiB of memory read between steps, outside the timed step: about
   the memory the env's own work walks through between two steps, which evicts SUMO's
   data from the caches). The vehicles drive on as SUMO drives them: no window upkeep,
   so the count is the state's for the replay's ``--replay-steps`` × 0.5 s;
4. **SUMO in the env**: ``simulationStep`` timed inside the env's timed steps of 1.

Per decision = per step ÷ K. Same process, same states, configurations alternating
state by state; medians over steps, then over states. Compare only within one run.

Run: ``timeout 900 .venv/bin/python benchmarks/bench_egos_floor.py`` (K = 1 and 8,
image + sensor, ~3 minutes; ``--ks 1 4 8 16``; ``--sensor-only``). Needs the 22 km
road's warmed-up states, which ``bench_egos.py`` builds on its first run (built here
too when missing, ~2 minutes, untimed).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import bench_egos as egos_bench
import libsumo
import numpy as np

from lanesim.sim.sumo import reading

#: Memory read between replayed steps by the third configuration (8 MiB).
SWEEP = np.ones(8 << 20, np.uint8)
#: The replay configurations: (name, subscriptions, memory read between steps).
REPLAYS = (("bare", False, False), ("subscribed", True, False), ("swept", True, True))


def _replay(config, state: Path, ego_ids: list[str], context_m: float, subscribe: bool,
            steps: int, sweep: bool = False) -> tuple[list[float], int]:
    """µs per step of bare libsumo from ``state`` (and the vehicles in it)."""
    libsumo.load(dataclasses.replace(config, load_state=state).args())
    present = set(libsumo.vehicle.getIDList())
    egos = [e for e in ego_ids if e in present]
    if subscribe:
        for ego in egos:
            libsumo.vehicle.subscribe(ego, reading.EGO_VARS)
            libsumo.vehicle.subscribeContext(ego, reading.CMD_GET_VEHICLE_VARIABLE, context_m,
                                             reading.NEIGHBOUR_VARS)
    vehicles = libsumo.vehicle.getIDCount()
    out = []
    for k in range(5 + steps):
        if sweep:
            SWEEP.sum()
        t0 = time.perf_counter_ns()
        libsumo.simulationStep()
        if subscribe:
            for ego in egos:
                libsumo.vehicle.getSubscriptionResults(ego)
                libsumo.vehicle.getContextSubscriptionResults(ego)
        if k >= 5:
            out.append((time.perf_counter_ns() - t0) / 1e3)
    return out, vehicles


def measure(scenario: Path, k: int, obs: dict, args) -> dict:
    env = egos_bench.make_vector(scenario, k, obs)
    rng = np.random.default_rng(k)
    try:
        env.reset(seed=k)
        for _ in range(args.warm_steps):
            env.step(rng.integers(0, 5, size=k))
        egos = env.egos
        sim = egos._sim
        in_env = []
        step = libsumo.simulationStep

        def timed_step(*a):
            t0 = time.perf_counter_ns()
            result = step(*a)
            in_env.append((time.perf_counter_ns() - t0) / 1e3)
            return result

        libsumo.simulationStep = timed_step  # the env calls it through the module
        try:
            timed = egos_bench.time_vector(env, args.steps, seed=100 + k)
        finally:
            libsumo.simulationStep = step
        folder = Path(tempfile.mkdtemp(prefix="egos_floor_"))
        states = []
        for n in range(args.steps):
            env.step(rng.integers(0, 5, size=k))
            if n % args.every == args.every - 1:
                path = folder / f"state{n}.xml"
                libsumo.simulation.saveState(str(path))
                states.append(path)
        config, ego_ids, context_m = sim.config, list(egos.ids), egos._context_m
        medians: dict[str, list[float]] = {name: [] for name, _, _ in REPLAYS}
        counts = []
        for i, state in enumerate(states):
            order = REPLAYS[i % len(REPLAYS):] + REPLAYS[:i % len(REPLAYS)]  # rotated
            for name, subscribe, sweep in order:
                us, vehicles = _replay(config, state, ego_ids, context_m, subscribe,
                                       args.replay_steps, sweep)
                medians[name].append(statistics.median(us))
                counts.append(vehicles)
    finally:
        env.close()  # its SUMO was reloaded above: it is only closed now
    bare_us, sub_us, swept_us = (statistics.median(medians[n]) for n, _, _ in REPLAYS)
    return {"k": k, "env": timed["decisions_per_s"], "vehicles": statistics.median(counts),
            "bare_step_us": bare_us, "sub_step_us": sub_us, "swept_step_us": swept_us,
            "env_step_us": statistics.median(in_env),
            "bare_per_decision_us": bare_us / k, "sub_per_decision_us": sub_us / k,
            "env_per_decision_us": 1e6 / timed["decisions_per_s"], "states": len(states)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ks", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--sensor-only", action="store_true")
    parser.add_argument("--warm-steps", type=int, default=260,
                        help="untimed steps first (the road's tiles drawn, windows filled)")
    parser.add_argument("--steps", type=int, default=260)
    parser.add_argument("--every", type=int, default=40)
    parser.add_argument("--replay-steps", type=int, default=40)
    args = parser.parse_args()
    folder = Path(tempfile.gettempdir()) / "lanesim_bench_egos"
    folder.mkdir(exist_ok=True)
    scenario = egos_bench.build_road(folder, egos_bench.long_km())
    egos_bench.warm_vector(scenario, [k for k in args.ks] + [100 + k for k in args.ks])
    obs = {"image": False} if args.sensor_only else {}
    rows = [measure(scenario, k, obs, args) for k in args.ks]
    print(f"\n{egos_bench.uptime()}; {egos_bench.lanesim_commit()}; "
          f"{'sensor only' if args.sensor_only else 'image + sensor'}, "
          f"{egos_bench.long_km()} km road\n")
    print("| K | vehicles in SUMO | bare step µs | + subscriptions µs | + subs + 8 MiB µs "
          "| SUMO step in the env µs | floor µs / decision | env µs / decision "
          "| env decisions/s | floor decisions/s (+ subs) | env ÷ floor |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        floor = 1e6 / r["sub_per_decision_us"]
        print(f"| {r['k']} | {r['vehicles']:.0f} | {r['bare_step_us']:,.0f} | "
              f"{r['sub_step_us']:,.0f} | {r['swept_step_us']:,.0f} | {r['env_step_us']:,.0f} | "
              f"{r['sub_per_decision_us']:,.0f} | "
              f"{r['env_per_decision_us']:,.0f} | {r['env']:,.0f} | {floor:,.0f} | "
              f"{r['env'] / floor:.2f} |")


if __name__ == "__main__":
    main()
