"""A road's alignment (its centre line in plan): straights and arcs joined without kinks.

:class:`Alignment` strings :class:`Piece` s together and answers where a point a
distance along the line (shifted sideways by a lane offset) lies, and which
polyline a stretch of it becomes — finely enough sampled on arcs that every lane
stays within a few centimetres of the true circle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: Arcs are sampled at least this finely (degrees of turn, metres of arc), which
#: keeps every lane within a few centimetres of the true circle.
ARC_STEP_DEG = 1.5
ARC_STEP_M = 10.0


@dataclass(frozen=True)
class Piece:
    """One piece of an alignment: a straight (``curvature_per_m == 0``) or a circular arc.

    Positive curvature turns left (counter-clockwise); the radius is ``1 / |curvature|``.
    """

    length_m: float
    curvature_per_m: float = 0.0

    @classmethod
    def arc(cls, radius_m: float, turn_deg: float) -> Piece:
        """An arc of ``radius_m`` turning ``turn_deg`` (positive = left)."""
        return cls(radius_m * math.radians(abs(turn_deg)), math.copysign(1.0 / radius_m, turn_deg))


class Alignment:
    """A road's alignment: pieces joined with matching headings (no kinks)."""

    def __init__(self, pieces: Sequence[Piece], start_xy: tuple[float, float] = (0.0, 0.0),
                 start_heading_deg: float = 0.0) -> None:
        self.pieces = tuple(p for p in pieces if p.length_m > 0)
        self._starts: list[tuple[float, float, float, float]] = []  # s, x, y, heading
        s, (x, y), heading = 0.0, start_xy, math.radians(start_heading_deg)
        for piece in self.pieces:
            self._starts.append((s, x, y, heading))
            x, y, heading = _advance(x, y, heading, piece, piece.length_m)
            s += piece.length_m
        self.length_m = s
        self.end = (x, y, heading)

    def _locate(self, s_m: float) -> tuple[int, float]:
        for i in reversed(range(len(self.pieces))):
            if s_m >= self._starts[i][0] - 1e-9:
                return i, s_m - self._starts[i][0]
        return 0, s_m

    def pose(self, s_m: float, offset_m: float = 0.0) -> tuple[float, float, float]:
        """Point ``s_m`` along the line, shifted ``offset_m`` to the left; with heading (rad)."""
        i, u = self._locate(min(max(s_m, 0.0), self.length_m))
        _, x, y, heading = self._starts[i]
        x, y, heading = _advance(x, y, heading, self.pieces[i], u)
        return x - offset_m * math.sin(heading), y + offset_m * math.cos(heading), heading

    def points(self, s0_m: float, s1_m: float, offset_m: float = 0.0) -> list[tuple[float, float]]:
        """The line from ``s0_m`` to ``s1_m`` at a lateral offset, as a polyline."""
        stations = {s0_m, s1_m}
        for (start, *_), piece in zip(self._starts, self.pieces, strict=True):
            end = start + piece.length_m
            if end <= s0_m or start >= s1_m:
                continue
            stations.update(s for s in (start, end) if s0_m < s < s1_m)
            if piece.curvature_per_m:
                radius_m = 1.0 / abs(piece.curvature_per_m)
                step_m = min(ARC_STEP_M, radius_m * math.radians(ARC_STEP_DEG))
                lo, hi = max(start, s0_m), min(end, s1_m)
                count = max(1, math.ceil((hi - lo) / step_m))
                stations.update(lo + (hi - lo) * k / count for k in range(1, count))
        return [self.pose(s, offset_m)[:2] for s in sorted(stations)]


def _advance(x: float, y: float, heading: float, piece: Piece, u_m: float
             ) -> tuple[float, float, float]:
    k = piece.curvature_per_m
    if k == 0.0:
        return x + u_m * math.cos(heading), y + u_m * math.sin(heading), heading
    end_heading = heading + k * u_m
    return (x + (math.sin(end_heading) - math.sin(heading)) / k,
            y - (math.cos(end_heading) - math.cos(heading)) / k,
            end_heading)
