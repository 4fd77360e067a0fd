"""Your own road as a lanesim scenario: build a highway, write its scenario TOML, drive it.

What it shows: the roads API (``lanesim.sim.roads``: ``HighwaySpec`` → plain XML
with ``highway_road`` → ``build`` with netconvert → ``check``), a scenario file
whose ``[network] path`` points at the built ``.net.xml``, and an episode on it
through ``gymnasium.make(..., scenario=PATH)``. Everything goes into ``--out``
(a new or empty folder). Run:

    .venv/bin/python examples/own_road.py --out runs/my_road

The same with the CLI (``lanesim net new`` writes and builds the road; the
scenario file is the one this script writes):

    .venv/bin/lanesim net new highway --lanes 4 --length-m 3000 --curve-radius-m 600 \\
        --out runs/my_road_cli
    .venv/bin/lanesim net check runs/my_road_cli/my_road_cli.net.xml
    .venv/bin/lanesim run runs/my_road/scenario.toml --agent sumo --out runs/my_road/run

Any network netconvert or netedit makes works the same way: point ``path`` at
its ``.net.xml`` (the ego's route defaults to the longest one through it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import lanesim  # noqa: F401  (registers the envs)
from lanesim.env import Action
from lanesim.sim.roads import HighwaySpec, build, check, highway_road

#: The scenario written next to the road; {net} is the network's file name.
SCENARIO = """\
# A scenario for the road next to this file (examples/own_road.py wrote both).
[network]
path = "{net}"                      # relative to this file

[traffic]
density_veh_h_lane = {density:g}     # background demand per lane
warmup_s = {warmup_s:g}              # traffic runs this long before the ego enters

[[traffic.vehicle_types]]
id = "car"
share = 0.8
speed_factor = 0.85
speed_dev = 0.15

[[traffic.vehicle_types]]
id = "truck"
share = 0.2
vclass = "truck"
length_m = 12.0
max_speed_mps = 22.2

[ego]
start_lane = "random"
safety = "sumo"                     # SUMO's checks stay on: refused, never crashed

[episode]
duration_s = {duration_s:g}
"""


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/my_road"),
                   help="folder for the road and its scenario (new, or empty)")
    p.add_argument("--lanes", type=int, default=4, help="lanes")
    p.add_argument("--length-m", type=float, default=3000.0, help="road length")
    p.add_argument("--curve-radius-m", type=float, action="append", default=None,
                   help="a curve of this radius (repeat for more; default: one of 600 m)")
    p.add_argument("--density", type=float, default=900.0, help="veh/h/lane")
    p.add_argument("--warmup-s", type=float, default=90.0, help="traffic warm-up")
    p.add_argument("--duration-s", type=float, default=60.0, help="episode duration")
    p.add_argument("--seed", type=int, default=0, help="reset seed")
    return p.parse_args(args)


def make_road(options: argparse.Namespace) -> Path:
    """Plain XML → ``.net.xml`` in ``options.out``; returns the network's path."""
    radii = tuple(options.curve_radius_m) if options.curve_radius_m else (600.0,)
    spec = HighwaySpec(lanes=options.lanes, length_m=options.length_m, curve_radii_m=radii)
    name = options.out.name.replace("-", "_") or "my_road"
    if options.out.exists() and any(options.out.iterdir()):
        raise SystemExit(f"{options.out} is not empty: give a new --out")
    options.out.mkdir(parents=True, exist_ok=True)
    highway_road(spec, name).write(options.out)   # NAME.nod.xml, NAME.edg.xml
    net_path = build(options.out).net_path        # netconvert, with a build record
    summary = check(net_path)                     # SUMO loads it; a usable route exists
    longest_m = max(route["length_m"] for route in summary["routes"])
    print(f"road: {net_path} ({summary['edges']} edges, {options.lanes} lanes, "
          f"longest route {longest_m:.0f} m)")
    return net_path


def write_scenario(options: argparse.Namespace, net_path: Path) -> Path:
    path = options.out / "scenario.toml"
    path.write_text(SCENARIO.format(net=net_path.name, density=options.density,
                                    warmup_s=options.warmup_s, duration_s=options.duration_s))
    print(f"scenario: {path}")
    return path


def drive(scenario: Path, seed: int) -> dict:
    """One episode at full speed ahead (SUMO keeps it safe); returns the KPI row."""
    with gym.make("lanesim/Highway-v0", scenario=str(scenario)) as env:
        env.reset(seed=seed)
        while True:
            _, _, terminated, truncated, info = env.step(int(Action.FASTER))
            if terminated or truncated:
                return info["kpi"]


def main(options: argparse.Namespace) -> dict:
    net_path = make_road(options)
    scenario = write_scenario(options, net_path)
    kpi = drive(scenario, options.seed)
    print(", ".join(f"{k} {kpi[k]:.1f}" if isinstance(kpi[k], float) else f"{k} {kpi[k]}"
                    for k in ("avg_speed_kmh", "distance_m", "overtakes", "lane_changes",
                              "collisions", "reason")))
    return kpi


if __name__ == "__main__":
    main(get_options())
