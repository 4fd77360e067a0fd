"""Regenerate the bundled road networks in ``lanesim/data/networks/`` from their parameters.

Each road is written as plain XML (``NAME.nod.xml``, ``NAME.edg.xml`` and, where
lanes start or end, ``NAME.con.xml``), built with ``lanesim.sim.roads.build`` into
``NAME.net.xml`` plus ``build.json``, and checked with ``lanesim.sim.roads.check``.
The output is deterministic: rerunning this script on the same SUMO release
changes no byte. Scenario files in the same folders are left alone.

    .venv/bin/python scripts/build_nets.py [--force] [--only NAME ...] [--out DIR]

The roads (driving east, lane 0 is the rightmost; all limits 36.1 m/s):

- ``highway3``: straight, 3 lanes, 6 km, edges ``e0..e5`` of 1 km.
- ``highway4_curved``: 4 lanes, 6 km: straights and arcs of 400 m (left),
  1000 m (right), 1000 m (left) and 400 m (right), each turning 40 degrees.
- ``onramp``: a 3-lane highway, 4 km; a 1-lane ramp (about 360 m) joins at
  1.5 km onto an acceleration lane, the rightmost of the 250 m edge ``merge``,
  which then ends (no connection beyond it), leaving 3 lanes.
- ``lanedrop``: 4 lanes for 2 km, then 3 lanes for 2 km; the leftmost lane ends
  (no connection beyond it), so the lanes that go on keep their index.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from lanesim.core.errors import LanesimError
from lanesim.sim import roads
from lanesim.sim.roads import Alignment, Connection, HighwaySpec, Piece, PlainRoad

SPEED_MPS = 36.1  # 130 km/h
RAMP_SPEED_MPS = 25.0  # 90 km/h
LANE_WIDTH_M = 3.5
NETS_DIR = Path(__file__).resolve().parent.parent / "lanesim" / "data" / "networks"


def highway3() -> PlainRoad:
    return roads.highway_road(HighwaySpec(lanes=3, length_m=6000.0, speed_mps=SPEED_MPS,
                                          lane_width_m=LANE_WIDTH_M), "highway3")


def highway4_curved() -> PlainRoad:
    spec = HighwaySpec(lanes=4, length_m=6000.0, curve_radii_m=(400.0, 1000.0, 1000.0, 400.0),
                       speed_mps=SPEED_MPS, lane_width_m=LANE_WIDTH_M, curve_turn_deg=40.0)
    return roads.highway_road(spec, "highway4_curved")


def _main_line(road: PlainRoad, alignment: Alignment, stations: Sequence[float], lanes: int,
               first_edge: int, first_node: int) -> list[str]:
    """Highway edges ``e<i>`` (nodes ``n<j>``) between consecutive stations.

    The alignment is the road's right edge, so lanes stay in line where the
    lane count changes on the left.
    """
    ids = []
    for i in range(len(stations) - 1):
        ids.append(road.add_edge(
            f"e{first_edge + i}", f"n{first_node + i}", f"n{first_node + i + 1}", alignment,
            stations[i], stations[i + 1], lanes=lanes, speed_mps=SPEED_MPS,
            lane_width_m=LANE_WIDTH_M))
    return ids


def onramp() -> PlainRoad:
    """3 lanes; a ramp joins at 1.5 km onto a 250 m acceleration lane; 4 km in all."""
    length_m, merge_m, accel_m = 4000.0, 1500.0, 250.0
    # The alignment is the right edge of the three through lanes.
    alignment = Alignment([Piece(length_m)])
    road = PlainRoad("onramp")
    before = _main_line(road, alignment, roads.split_stations(0.0, merge_m), 3, 0, 0)
    merge_node = f"n{len(before)}"
    end_node = f"n{len(before) + 1}"
    # The acceleration lane is one lane width right of the through lanes.
    road.add_edge("merge", merge_node, end_node, alignment, merge_m, merge_m + accel_m,
                  lanes=4, speed_mps=SPEED_MPS, lane_width_m=LANE_WIDTH_M,
                  right_edge_offset_m=-LANE_WIDTH_M)
    after = _main_line(road, alignment, roads.split_stations(merge_m + accel_m, length_m), 3,
                       len(before), len(before) + 1)

    # The ramp comes in from the right at 6 degrees and bends parallel just
    # before the merge, ending on the centre of the acceleration lane.
    ramp_turn_deg = 6.0
    ramp_shape = Alignment([Piece(300.0), Piece.arc(600.0, -ramp_turn_deg)],
                           start_heading_deg=ramp_turn_deg)
    end_x, end_y, _ = ramp_shape.end
    target_x, target_y, _ = alignment.pose(merge_m, -LANE_WIDTH_M / 2)
    ramp = Alignment(ramp_shape.pieces, (target_x - end_x, target_y - end_y), ramp_turn_deg)
    road.add_edge("ramp", "ramp_start", merge_node, ramp, 0.0, ramp.length_m, lanes=1,
                  speed_mps=RAMP_SPEED_MPS, lane_width_m=LANE_WIDTH_M,
                  right_edge_offset_m=-LANE_WIDTH_M / 2, priority=1)

    last_before, first_after = before[-1], after[0]
    road.connections += [Connection("ramp", "merge", 0, 0)]
    road.connections += [Connection(last_before, "merge", lane, lane + 1) for lane in range(3)]
    # Lane 0 of "merge" (the acceleration lane) has no connection: it ends, and
    # SUMO's lane-change model moves its vehicles left before the end.
    road.connections += [Connection("merge", first_after, lane + 1, lane) for lane in range(3)]
    return road


def lanedrop() -> PlainRoad:
    """4 lanes for 2 km, then the leftmost lane ends; 3 lanes for 2 km more."""
    drop_m, length_m = 2000.0, 4000.0
    # The alignment is the road's right edge, so lanes 0-2 run straight on.
    alignment = Alignment([Piece(length_m)])
    road = PlainRoad("lanedrop")
    four = _main_line(road, alignment, roads.split_stations(0.0, drop_m), 4, 0, 0)
    three = _main_line(road, alignment, roads.split_stations(drop_m, length_m), 3,
                       len(four), len(four))
    # Lane 3 of the last 4-lane edge has no connection: it ends at the drop.
    road.connections += [Connection(four[-1], three[0], lane, lane) for lane in range(3)]
    return road


ROADS: dict[str, Callable[[], PlainRoad]] = {
    "highway3": highway3,
    "highway4_curved": highway4_curved,
    "onramp": onramp,
    "lanedrop": lanedrop,
}


def get_options(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", choices=sorted(ROADS), help="build only these")
    parser.add_argument("--out", type=Path, default=NETS_DIR,
                        help="folder holding one sub-folder per road "
                             "(default: lanesim/data/networks/)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite networks changed since they were built")
    return parser.parse_args(argv)


def main(options: argparse.Namespace) -> int:
    for name in options.only or ROADS:
        folder = options.out / name
        ROADS[name]().write(folder)
        try:
            result = roads.build(folder, force=options.force)
            summary = roads.check(result.net_path)
        except LanesimError as err:
            sys.stderr.write(f"build_nets: error: {err.line()}\n")
            return 2
        lanes = sorted(set(summary["lanes_per_edge"].values()))
        route = summary["routes"][0]
        print(f"{name}: {summary['edges']} edges, lanes {lanes}, "
              f"longest route {route['length_m']:.0f} m over {len(route['edges'])} edges, "
              f"{summary['route_count']} route(s)"
              + ("" if result.rebuilt else " (up to date)"))
    return 0


if __name__ == "__main__":
    sys.exit(main(get_options()))
