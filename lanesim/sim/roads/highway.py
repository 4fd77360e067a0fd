"""The highway generator behind ``lanesim net new highway``.

:class:`HighwaySpec` is the few parameters a one-way motorway needs (lanes,
length, curve radii, speed limit, lane width), whose rules are the ranges a
study road can have; :func:`highway_road` turns it into a
:class:`~lanesim.sim.roads.plain.PlainRoad` with edges no longer than a kilometre.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from lanesim.core.config import check, not_allowed, option
from lanesim.core.errors import LanesimError
from lanesim.sim.roads.geometry import Alignment, Piece
from lanesim.sim.roads.plain import PlainRoad

#: Upper limits of ``net new highway``: far beyond any study road, well short of
#: a netconvert run that fills the disk or memory.
MAX_HIGHWAY_LENGTH_M = 100_000.0
MAX_CURVES = 50
MAX_CURVE_RADIUS_M = 100_000.0
#: Generated edges are at most this long, so a scenario can name where to start.
MAX_EDGE_LENGTH_M = 1000.0

#: How errors name a spec.
WHERE = "net new highway"
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class HighwaySpec:
    """What ``lanesim net new highway`` builds: a one-way motorway."""

    lanes: int = option(3, min=1, max=8, doc="Lanes on every edge.")
    length_m: float = option(4000.0, min=200.0, max=MAX_HIGHWAY_LENGTH_M,
                             doc="Length of the centre line.")
    curve_radii_m: tuple[float, ...] = option(
        (), min=0.0, min_open=True, max=MAX_CURVE_RADIUS_M,
        rule=(lambda radii: len(radii) <= MAX_CURVES, f"at most {MAX_CURVES} curves"),
        doc="Radii of the curves in driving order; they turn left, right, left, ...")
    speed_mps: float = option(36.1, min=1.0, max=70.0,
                              doc="Speed limit on every lane (36.1 m/s = 130 km/h).")
    lane_width_m: float = option(3.5, min=2.5, max=5.0, doc="Width of every lane.")
    curve_turn_deg: float = option(40.0, min=0.0, min_open=True, max=90.0,
                                   doc="How far each curve turns; less when the curves would "
                                       "take over half the road.")

    def __post_init__(self) -> None:
        check(self, WHERE)
        # The one rule between fields: a curve no tighter than the road is wide.
        road_width_m = self.lanes * self.lane_width_m
        tightest_m = max(30.0, 2 * road_width_m)
        for i, radius_m in enumerate(self.curve_radii_m):
            if radius_m < tightest_m:
                raise not_allowed(WHERE, f"curve_radii_m[{i}]", radius_m,
                                  f"at least {tightest_m:g} m, or the curve is too tight for "
                                  f"a {road_width_m:g} m wide road")

    def pieces(self) -> list[Piece]:
        """Straights and arcs alternating: S, A, S, A, ..., S (all straights equally long)."""
        if not self.curve_radii_m:
            return [Piece(self.length_m)]
        turn_rad = math.radians(self.curve_turn_deg)
        arcs_m = sum(self.curve_radii_m) * turn_rad
        # Curves may take at most half the road, so straights still separate them.
        turn_deg = self.curve_turn_deg * min(1.0, 0.5 * self.length_m / arcs_m)
        straight_m = (self.length_m - sum(self.curve_radii_m) * math.radians(turn_deg)) \
            / (len(self.curve_radii_m) + 1)
        pieces = [Piece(straight_m)]
        for i, radius_m in enumerate(self.curve_radii_m):
            pieces += [Piece.arc(radius_m, turn_deg if i % 2 == 0 else -turn_deg),
                       Piece(straight_m)]
        return pieces


def split_stations(s0_m: float, s1_m: float, max_length_m: float = MAX_EDGE_LENGTH_M
                   ) -> list[float]:
    """Stations cutting ``[s0_m, s1_m]`` into equal parts no longer than ``max_length_m``."""
    count = max(1, math.ceil((s1_m - s0_m) / max_length_m - 1e-9))
    return [s0_m + (s1_m - s0_m) * i / count for i in range(count + 1)]


def highway_road(spec: HighwaySpec, name: str) -> PlainRoad:
    """Plain XML for ``spec``: edges ``e0, e1, ...`` (nodes ``n0, n1, ...``).

    Edges end where a straight meets a curve and every kilometre, so a curve
    lies within one edge unless it is longer than that.
    """
    alignment = Alignment(spec.pieces())
    stations, start_m = [0.0], 0.0
    for piece in alignment.pieces:
        stations += split_stations(start_m, start_m + piece.length_m)[1:]
        start_m += piece.length_m
    road = PlainRoad(name)
    for i in range(len(stations) - 1):
        road.add_edge(f"e{i}", f"n{i}", f"n{i + 1}", alignment, stations[i], stations[i + 1],
                      lanes=spec.lanes, speed_mps=spec.speed_mps,
                      lane_width_m=spec.lane_width_m,
                      # The alignment is the road's centre line.
                      right_edge_offset_m=-spec.lanes * spec.lane_width_m / 2)
    return road


def check_name(name: str, where: str) -> str:
    """A road name usable as a file name prefix (letters, digits, ``_``, ``-``, ``.``)."""
    if not _NAME_RE.match(name) or name.endswith((".net", ".xml")):
        raise LanesimError(where, f"road name {name!r} is not usable in file names",
                           "use letters, digits, '_' and '-', e.g. --name my_highway")
    return name
