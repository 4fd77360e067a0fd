"""How much does lane choice matter in a scenario? sumo vs keep_lane vs free flow.

Runs SUMO's own driver (``sumo``), the lane keeper (``keep_lane``) and the ego
alone on the road (free flow: the same scenario with no background traffic)
over several seeds, with observations off (only the ego vector) since only
KPIs are compared, and prints mean speeds side by side. Used to tune
``highway3/dense`` so that the gap between keep_lane and free flow is large.

Run: ``.venv/bin/python studies/tune_dense.py [--scenario highway3/dense] [--seeds 6]``
and try densities with ``--density 900 1200 1500``.
"""

from __future__ import annotations

import argparse
import statistics

from lanesim.agents.registry import ego_driver_for, make_agent
from lanesim.env import LanesimEnv
from lanesim.env.episode import run_episode

NO_IMAGES = {"observation": {"image": False, "sensor": False, "ego": True}}


def mean_speed_kmh(scenario: str, agent: str, seeds: int, overrides: dict) -> tuple:
    env = LanesimEnv(scenario, ego_driver=ego_driver_for(agent), overrides=overrides)
    policy = make_agent(agent, env.observation_space)
    try:
        rows = [run_episode(env, policy, seed, 0) for seed in range(seeds)]
    finally:
        env.close()
    speeds = [r["avg_speed_kmh"] for r in rows]
    return statistics.mean(speeds), statistics.stdev(speeds) if len(speeds) > 1 else 0.0, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="highway3/dense")
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--density", type=float, nargs="*", default=[None])
    args = parser.parse_args()
    print(f"{'scenario':16s} {'veh/h/lane':>10s} {'free km/h':>10s} {'sumo km/h':>14s} "
          f"{'keep_lane km/h':>15s} {'sumo/keep':>9s} {'free/keep':>9s} {'sumo LC/km':>10s}")
    for density in args.density:
        traffic = {"density_veh_h_lane": density} if density is not None else {}
        overrides = {**NO_IMAGES, "traffic": traffic}
        free, _, _ = mean_speed_kmh(args.scenario, "sumo", 2,
                                    {**NO_IMAGES, "traffic": {"density_veh_h_lane": 0.0}})
        sumo, sumo_sd, sumo_rows = mean_speed_kmh(args.scenario, "sumo", args.seeds, overrides)
        keep, keep_sd, _ = mean_speed_kmh(args.scenario, "keep_lane", args.seeds, overrides)
        lc = statistics.mean(r["lane_changes_per_km"] for r in sumo_rows)
        label = f"{density:g}" if density is not None else "scenario"
        print(f"{args.scenario:16s} {label:>10s} {free:10.1f} {sumo:8.1f} ±{sumo_sd:4.1f} "
              f"{keep:9.1f} ±{keep_sd:4.1f} {sumo / keep:9.2f} {free / keep:9.2f} {lc:10.2f}")


if __name__ == "__main__":
    main()
