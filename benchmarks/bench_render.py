"""Speed of the bird's-eye renderer and the ray sensor on a synthetic highway scene.

An ego drives the middle lane of the bundled ``highway3`` (or ``--net``, a
straight road heading east) at 30 m/s, one call per decision (0.5 s of travel,
wrapping round near the road's end), with 20 vehicles around it in all lanes
(a quarter of them trucks, some mid lane change). Prints the median and mean
µs per call of: rendering the full frame, downsampling it to the observation
image, drawing the observation image directly as the env does (over the full
frame's 100 m × 100 m, and over 30 m × 120 m with 0.75 of it ahead), a sensor
read, and a sensor read with road edges. The mean includes the occasional
road-tile build as the view moves on. Run:
``.venv/bin/python benchmarks/bench_render.py [--calls 500]``.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from lanesim.core.bundled import networks_root
from lanesim.observe.render import (
    BirdsEyeRenderer,
    RenderOptions,
    gray,
    observation_image,
    observation_renderer,
)
from lanesim.observe.sensor import RaySensor
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import EgoState, Neighbours

EGO_SPEED_MPS = 30.0
DECISION_S = 0.5


def get_options(args: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--net", type=Path, default=None,
                        help="a straight east-bound .net.xml (default: bundled highway3)")
    parser.add_argument("--edge", default="e1", help="edge whose lanes place the vehicles")
    parser.add_argument("--calls", type=int, default=500, help="calls per measurement")
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--size", type=int, default=320, help="frame side, px")
    parser.add_argument("--seed", type=int, default=0)
    return parser.parse_args(args)


def scene(network: RoadNetwork, edge_id: str, calls: int, vehicles: int,
          seed: int) -> list[tuple[EgoState, Neighbours]]:
    """Ego states and neighbourhoods along the edge, one per call, drawn once up front."""
    rng = np.random.default_rng(seed)
    edge = network.edges[edge_id]
    lanes_y = np.array([lane.shape[0, 1] for lane in edge.lanes])
    x_min, _, x_max, _ = network.bounds
    x0, travel_m = x_min + 100.0, x_max - x_min - 200.0
    offsets_m = rng.uniform(-80.0, 80.0, vehicles)
    lanes = rng.integers(0, len(lanes_y), vehicles)
    heavy = rng.random(vehicles) < 0.25
    length = np.where(heavy, 12.0, 4.5)
    width = np.where(heavy, 2.5, 1.8)
    types = tuple("truck" if h else "car" for h in heavy)
    steps = []
    for k in range(calls):
        ego_x = x0 + (k * EGO_SPEED_MPS * DECISION_S) % travel_m
        ego = EgoState(x_m=ego_x + 2.5, y_m=float(lanes_y[1]), angle_deg=90.0,
                       speed_mps=EGO_SPEED_MPS, length_m=5.0, width_m=1.8, lane_index=1,
                       lane_id=edge.lanes[1].id, road_id=edge_id, lane_pos_m=ego_x,
                       lateral_offset_m=0.0, odometer_m=ego_x, leader_id=None,
                       leader_gap_m=math.inf)
        angle = 90.0 + rng.normal(0.0, 2.0, vehicles)
        front = np.stack([ego_x + offsets_m + length / 2,
                          lanes_y[lanes] + rng.normal(0.0, 0.3, vehicles)], axis=1)
        steps.append((ego, Neighbours(
            ids=tuple(f"v{i}" for i in range(vehicles)), front_xy_m=front, angle_deg=angle,
            speed_mps=np.full(vehicles, 28.0), length_m=length, width_m=width,
            lane_index=lanes, lane_pos_m=front[:, 0], road_ids=(edge_id,) * vehicles,
            type_ids=types)))
    return steps


def timed(call: Callable[[int], object], calls: int) -> tuple[float, float]:
    """Median and mean µs of ``call(k)`` for k = 0 .. calls-1."""
    times = []
    for k in range(calls):
        t0 = time.perf_counter()
        call(k)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6, statistics.fmean(times) * 1e6


def main(options: argparse.Namespace) -> None:
    net_path = options.net or networks_root() / "highway3" / \
        "highway3.net.xml"
    network = RoadNetwork(net_path)
    steps = scene(network, options.edge, options.calls, options.vehicles, options.seed)
    renderer = BirdsEyeRenderer(network, RenderOptions(size_px=options.size))
    sensor = RaySensor()
    sensor_edges = RaySensor(road_edges=True, network=network)
    frame = renderer.render(*steps[0])
    image = observation_renderer(network, renderer.options, 80)
    narrow = observation_renderer(network, renderer.options, 80, 30.0, 120.0, 0.75)
    rows = [
        (f"render {options.size}x{options.size}, {options.vehicles} vehicles",
         timed(lambda k: renderer.render(*steps[k]), options.calls)),
        ("observation_image 80x80", timed(lambda k: observation_image(frame), options.calls)),
        ("observation image drawn 80x80, 100 x 100 m",
         timed(lambda k: gray(image.render(*steps[k])), options.calls)),
        ("observation image drawn 80x80, 30 x 120 m",
         timed(lambda k: gray(narrow.render(*steps[k])), options.calls)),
        (f"sensor read, 360 rays, {options.vehicles} vehicles",
         timed(lambda k: sensor.read(*steps[k]), options.calls)),
        ("sensor read + road edges",
         timed(lambda k: sensor_edges.read(*steps[k]), options.calls)),
    ]
    print(f"{network.name}, {options.calls} calls each, ego at {EGO_SPEED_MPS:g} m/s, "
          f"{DECISION_S:g} s per call; "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}, OpenCV {cv2.__version__} ({cv2.getNumThreads()} threads)")
    print(f"{'call':42s} {'median µs':>10s} {'mean µs':>9s}")
    for name, (median_us, mean_us) in rows:
        print(f"{name:42s} {median_us:10.1f} {mean_us:9.1f}")


if __name__ == "__main__":
    main(get_options())
