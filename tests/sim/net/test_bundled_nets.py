"""The bundled roads in ``lanesim/data/networks/``: usable, shaped as promised, and reproducible."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import sumolib

from lanesim.core.errors import LanesimError
from lanesim.sim import roads
from lanesim.sim.network import RoadNetwork

BUNDLED = ["highway3", "highway4_curved", "lanedrop", "onramp"]
REPO = Path(__file__).resolve().parents[3]


def _lanes_along(network: RoadNetwork, route: tuple[str, ...]) -> list[int]:
    return [network.edges[e].lane_count for e in route]


def _headings_deg(shape: np.ndarray) -> np.ndarray:
    steps = np.diff(shape, axis=0)
    steps = steps[np.linalg.norm(steps, axis=1) > 1e-6]
    return np.degrees(np.unwrap(np.arctan2(steps[:, 1], steps[:, 0])))


def test_bundled_names_and_paths():
    assert set(BUNDLED) <= set(roads.bundled_names())
    path = roads.bundled_net_path("highway3")
    assert path.name == "highway3.net.xml" and path.is_file()
    with pytest.raises(LanesimError, match="highway3"):
        roads.bundled_net_path("highway9")


@pytest.mark.sumo
@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_network_passes_check(name):
    summary = roads.check(roads.bundled_net_path(name))
    assert summary["routes"][0]["length_m"] >= 3000
    assert summary["speed_limits_mps"][-1] == pytest.approx(36.1)


def test_highway3_is_straight_with_three_lanes():
    network = RoadNetwork(roads.bundled_net_path("highway3"))
    assert {e.lane_count for e in network.edges.values()} == {3}
    route = network.check_usable()
    assert network.route_length_m(route) >= 4000
    for edge in network.edges.values():
        for lane in edge.lanes:
            assert 3.2 <= lane.width_m <= 3.5
            assert np.ptp(lane.shape[:, 1]) < 1e-6  # straight east


def test_highway4_curved_has_four_lanes_and_curves_both_ways():
    network = RoadNetwork(roads.bundled_net_path("highway4_curved"))
    assert {e.lane_count for e in network.edges.values()} == {4}
    route = network.check_usable()
    assert network.route_length_m(route) >= 4000
    lane0 = np.concatenate([network.edges[e].lanes[0].shape for e in route])
    turns = np.diff(_headings_deg(lane0))
    assert np.sum(np.abs(turns)) > 30
    assert turns.max() > 0.5 and turns.min() < -0.5  # left and right
    assert np.abs(turns).max() < 3.0  # no kinks: a few degrees per shape point at most

    # Radii of the arcs, from the centre line's curvature (heading change per metre).
    radii = set()
    for edge_id in route:
        centre = np.mean([lane.shape for lane in network.edges[edge_id].lanes], axis=0)
        heading = np.radians(_headings_deg(centre))
        length_m = np.sum(np.linalg.norm(np.diff(centre, axis=0), axis=1))
        turn = abs(heading[-1] - heading[0])
        if turn > math.radians(5):
            radii.add(round(length_m / turn / 100) * 100)
    assert radii == {400, 1000}


def test_onramp_ramp_joins_an_acceleration_lane():
    path = roads.bundled_net_path("onramp")
    network = RoadNetwork(path)
    main = network.check_usable()
    assert "ramp" not in main, "the longest route must be the main highway"
    assert network.route_length_m(main) >= 3000
    ramp = network.edges["ramp"]
    assert ramp.lane_count == 1
    assert ramp.outgoing == ("merge",)
    lanes = _lanes_along(network, main)
    assert lanes[lanes.index(4) - 1] == 3 and lanes[lanes.index(4) + 1] == 3
    assert lanes.count(4) == 1 and network.edges["merge"].length_m == pytest.approx(250, abs=10)

    net = sumolib.net.readNet(str(path))
    merge = net.getEdge("merge")
    assert [c.getFromLane().getID() for c in ramp_connections(net)] == ["ramp_0"]
    assert [c.getToLane().getIndex() for c in ramp_connections(net)] == [0]
    assert merge.getLane(0).getOutgoing() == [], "the acceleration lane must end"
    assert all(merge.getLane(i).getOutgoing() for i in (1, 2, 3))


def ramp_connections(net):
    return net.getEdge("ramp").getOutgoing()[net.getEdge("merge")]


def test_lanedrop_goes_from_four_lanes_to_three():
    path = roads.bundled_net_path("lanedrop")
    network = RoadNetwork(path)
    route = network.check_usable()
    assert network.route_length_m(route) >= 3000
    lanes = _lanes_along(network, route)
    assert lanes == sorted(lanes, reverse=True) and lanes[0] == 4 and lanes[-1] == 3
    last_four = route[lanes.index(3) - 1]
    first_three = route[lanes.index(3)]

    net = sumolib.net.readNet(str(path))
    dropped = net.getEdge(last_four).getLane(3)
    assert dropped.getOutgoing() == [], "the leftmost lane ends at the drop"
    for index in range(3):  # the lanes that go on keep index and position
        before = network.edges[last_four].lanes[index].shape
        after = network.edges[first_three].lanes[index].shape
        assert before[-1, 1] == pytest.approx(after[0, 1])


@pytest.mark.sumo
def test_bundled_networks_are_reproducible(tmp_path):
    """scripts/build_nets.py rebuilds the committed files byte for byte."""
    spec = importlib.util.spec_from_file_location("build_nets", REPO / "scripts" / "build_nets.py")
    build_nets = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_nets)
    assert build_nets.main(build_nets.get_options(["--out", str(tmp_path)])) == 0
    for name in BUNDLED:
        committed = REPO / "lanesim/data/networks" / name
        for rebuilt in sorted((tmp_path / name).iterdir()):
            assert rebuilt.read_bytes() == (committed / rebuilt.name).read_bytes(), rebuilt.name
