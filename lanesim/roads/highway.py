"""The highway generator behind ``lanesim net new highway``.

:class:`HighwaySpec` is the few parameters a one-way motorway needs (lanes,
length, curve radii, speed limit, lane width), checked against the ranges a
study road can have; :func:`highway_road` turns it into a
:class:`~lanesim.roads.plain.PlainRoad` with edges no longer than a kilometre.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from lanesim.errors import LanesimError
from lanesim.roads.geometry import Alignment, Piece
from lanesim.roads.plain import PlainRoad

#: Upper limits of ``net new highway``: far beyond any study road, well short of
#: a netconvert run that fills the disk or memory.
MAX_HIGHWAY_LENGTH_M = 100_000.0
MAX_CURVES = 50
MAX_CURVE_RADIUS_M = 100_000.0
#: Generated edges are at most this long, so a scenario can name where to start.
MAX_EDGE_LENGTH_M = 1000.0

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class HighwaySpec:
    """What ``lanesim net new highway`` builds: a one-way motorway."""

    lanes: int = 3
    """Lanes on every edge, 1..8."""
    length_m: float = 4000.0
    """Length of the centre line, at least 200 m."""
    curve_radii_m: tuple[float, ...] = ()
    """Radii of the curves in driving order; they turn left, right, left, ..."""
    speed_mps: float = 36.1
    """Speed limit on every lane (36.1 m/s = 130 km/h)."""
    lane_width_m: float = 3.5
    """Width of every lane."""
    curve_turn_deg: float = 40.0
    """How far each curve turns; less when the curves would take over half the road."""

    def validate(self, where: str = "highway") -> None:
        """Raise a LanesimError naming the first parameter out of range."""
        def bad(option: str, what: str, hint: str) -> LanesimError:
            return LanesimError(f"{where} {option}", what, hint)

        if isinstance(self.lanes, bool) or not isinstance(self.lanes, int) \
                or not 1 <= self.lanes <= 8:
            raise bad("--lanes", f"must be a whole number from 1 to 8, got {self.lanes}",
                      "a highway has 1 to 8 lanes")
        if not math.isfinite(self.length_m) or self.length_m < 200:
            raise bad("--length-m", f"must be at least 200, got {self.length_m:g}",
                      "give the road's length in metres")
        if self.length_m > MAX_HIGHWAY_LENGTH_M:
            raise bad("--length-m", f"must be at most {MAX_HIGHWAY_LENGTH_M:.0f}, got "
                      f"{self.length_m:g}", "split a longer study road into several")
        if not math.isfinite(self.speed_mps) or not 1 <= self.speed_mps <= 70:
            raise bad("--speed-mps", f"must be from 1 to 70, got {self.speed_mps:g}",
                      "the limit is in metres per second: 36.1 m/s = 130 km/h")
        if not math.isfinite(self.lane_width_m) or not 2.5 <= self.lane_width_m <= 5.0:
            raise bad("--lane-width-m", f"must be from 2.5 to 5.0, got {self.lane_width_m:g}",
                      "motorway lanes are 3.2 to 3.75 m wide")
        road_width_m = self.lanes * self.lane_width_m
        if len(self.curve_radii_m) > MAX_CURVES:
            raise bad("--curve-radius-m", f"{len(self.curve_radii_m)} curves",
                      f"give at most {MAX_CURVES}")
        for radius_m in self.curve_radii_m:
            if not math.isfinite(radius_m) or not 0 < radius_m <= MAX_CURVE_RADIUS_M:
                raise bad("--curve-radius-m", f"must be greater than 0 and at most "
                          f"{MAX_CURVE_RADIUS_M:.0f}, got {radius_m:g}",
                          "give each curve's radius in metres")
            if radius_m < max(30.0, 2 * road_width_m):
                raise bad("--curve-radius-m",
                          f"{radius_m:g} m is too tight for a {road_width_m:g} m wide road",
                          f"use at least {max(30.0, 2 * road_width_m):g} m")
        if not math.isfinite(self.curve_turn_deg) or not 0 < self.curve_turn_deg <= 90:
            raise bad("--curve-turn-deg", f"must be in (0, 90], got {self.curve_turn_deg:g}",
                      "each curve turns by this many degrees")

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
    spec.validate()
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
