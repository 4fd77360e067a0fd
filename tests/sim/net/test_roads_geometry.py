"""Unit tests of road generation in ``lanesim.sim.roads`` on hand-checked geometry."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pytest

from lanesim.core.errors import LanesimError
from lanesim.sim import roads
from lanesim.sim.roads import Alignment, HighwaySpec, Piece


def test_quarter_circle_left_ends_where_expected():
    # East from the origin, a 100 m radius turning 90 degrees left ends at (100, 100), north.
    alignment = Alignment([Piece.arc(100.0, 90.0)])
    x, y, heading = alignment.end
    assert (x, y) == pytest.approx((100.0, 100.0))
    assert heading == pytest.approx(math.pi / 2)
    assert alignment.length_m == pytest.approx(50 * math.pi)
    # Halfway, 10 m left of the line is 10 m closer to the circle's centre (0, 100).
    px, py, _ = alignment.pose(alignment.length_m / 2, offset_m=10.0)
    assert math.hypot(px, py - 100.0) == pytest.approx(90.0)


def test_arc_points_lie_on_the_circle_and_are_fine_enough():
    alignment = Alignment([Piece(50.0), Piece.arc(400.0, -30.0), Piece(50.0)])
    points = alignment.points(50.0, 50.0 + alignment.pieces[1].length_m, offset_m=-2.0)
    centre = (50.0, -400.0)  # right turn from heading east at (50, 0)
    for x, y in points:
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(398.0, abs=1e-6)
    gaps = [math.dist(a, b) for a, b in zip(points, points[1:], strict=False)]
    assert max(gaps) <= roads.ARC_STEP_M + 1e-9
    assert len(points) >= 30 / roads.ARC_STEP_DEG


def test_highway_pieces_alternate_and_add_up():
    spec = HighwaySpec(lanes=4, length_m=6000.0, curve_radii_m=(400.0, 1000.0))
    pieces = spec.pieces()
    assert [p.curvature_per_m > 0 for p in pieces[1::2]] == [True, False]  # left, then right
    assert [abs(1 / p.curvature_per_m) for p in pieces[1::2]] == pytest.approx([400, 1000])
    assert sum(p.length_m for p in pieces) == pytest.approx(6000.0)
    straights = [p.length_m for p in pieces[0::2]]
    assert max(straights) == pytest.approx(min(straights))


def test_curves_shrink_to_fit_a_short_road():
    spec = HighwaySpec(length_m=400.0, curve_radii_m=(1000.0,))
    arc = spec.pieces()[1]
    assert arc.length_m == pytest.approx(200.0)  # half the road at most
    assert sum(p.length_m for p in spec.pieces()) == pytest.approx(400.0)


def test_split_stations_keeps_edges_under_a_kilometre():
    assert roads.split_stations(0.0, 1000.0) == [0.0, 1000.0]
    assert roads.split_stations(0.0, 2500.0) == pytest.approx([0, 2500 / 3, 5000 / 3, 2500])


def test_highway_road_writes_plain_xml(tmp_path):
    road = roads.highway_road(HighwaySpec(lanes=2, length_m=2000.0), "two")
    written = road.write(tmp_path)
    assert [p.name for p in written] == ["two.nod.xml", "two.edg.xml"]
    edges = ET.parse(tmp_path / "two.edg.xml").getroot().findall("edge")
    assert [e.get("id") for e in edges] == ["e0", "e1"]
    assert {e.get("numLanes") for e in edges} == {"2"}
    assert {e.get("spreadType") for e in edges} == {"center"}
    nodes = ET.parse(tmp_path / "two.nod.xml").getroot().findall("node")
    assert [(n.get("x"), n.get("y")) for n in nodes] == [
        ("0.00", "0.00"), ("1000.00", "0.00"), ("2000.00", "0.00")]


@pytest.mark.parametrize(("values", "line"), [
    ({"lanes": 0}, "lanes = 0 is out of range (lanes must be >= 1 and <= 8)"),
    ({"lanes": 2.0}, "lanes = 2.0 is not a whole number"),
    ({"length_m": 150.0}, "length_m = 150.0 is out of range"),
    ({"curve_radii_m": (float("nan"),)}, "curve_radii_m[0] = nan is not a finite number"),
    ({"curve_radii_m": (400.0, 0.0)}, "curve_radii_m[1] = 0.0 is out of range"),
    ({"curve_radii_m": (500.0,) * 51}, "curve_radii_m must be at most 50 curves"),
    ({"lanes": 8, "curve_radii_m": (50.0,)}, "curve_radii_m[0] = 50.0 is not allowed "
     "(curve_radii_m[0] must be at least 56 m, or the curve is too tight for a 28 m wide road)"),
    ({"speed_mps": 80.0}, "speed_mps = 80.0 is out of range (speed_mps must be >= 1 and <= 70)"),
    ({"lane_width_m": 2.0}, "lane_width_m = 2.0 is out of range"),
    ({"curve_turn_deg": 0.0}, "curve_turn_deg = 0.0 is out of range"),
])
def test_a_bad_spec_is_refused_in_one_line_naming_the_field(values, line):
    with pytest.raises(LanesimError) as raised:
        HighwaySpec(**values)
    assert raised.value.where == "net new highway"
    assert line in raised.value.line() and "\n" not in raised.value.line()
