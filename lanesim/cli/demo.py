"""``lanesim demo``: the job `make demo` runs on the bundled scenarios.

Checks every bundled road network, then drives ``highway3/dense`` with SUMO's
own driver for 60 simulated seconds and prints what happened.
"""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="check the bundled roads and run a short episode",
                       description=__doc__)
    p.add_argument("--sim-seconds", type=float, default=60.0)
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.env import HighwayEnv
    from lanesim.roads import bundled_names, bundled_net_path, check

    print("bundled road networks:")
    for name in bundled_names():
        summary = check(bundled_net_path(name))
        route = summary["routes"][0]
        print(f"  {name:16s} ok  {summary['edges']:2d} edges, longest route "
              f"{route['length_m'] / 1000:.1f} km, up to {route['max_lanes']} lanes")
    env = HighwayEnv("highway3/dense", ego_driver="sumo",
                     overrides={"episode": {"duration_s": options.sim_seconds}})
    try:
        _, info = env.reset(seed=0)
        while True:
            _, _, terminated, truncated, info = env.step(1)
            if terminated or truncated:
                break
        kpi = info["kpi"]
        inserted = env.vehicles_inserted
    finally:
        env.close()
    print(f"highway3/dense, SUMO driving the ego for {kpi['sim_time_s']:.0f} s "
          f"(seed 0): {inserted} vehicles inserted; ego mean speed {kpi['avg_speed_kmh']:.1f} km/h, "
          f"{kpi['distance_m']:.0f} m, {kpi['overtakes']} overtakes, "
          f"{kpi['lane_changes']} lane changes, {kpi['collisions']} collisions")
    return 0
