"""SUMO plain XML: the nodes, edges and connections of a road, written as sources.

A :class:`PlainRoad` collects what ``NAME.nod.xml``, ``NAME.edg.xml`` and
``NAME.con.xml`` hold — edges cut from an :class:`~lanesim.sim.roads.geometry.Alignment`
with their lanes kept in line — and writes them through the atomic helper, ready
for :func:`~lanesim.sim.roads.build.build`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from lanesim.core import atomic
from lanesim.sim.roads.geometry import Alignment


@dataclass(frozen=True)
class RoadEdge:
    """One edge of plain XML; ``shape`` is its centre line (netconvert ``spreadType="center"``)."""

    id: str
    from_node: str
    to_node: str
    lanes: int
    speed_mps: float
    lane_width_m: float
    shape: tuple[tuple[float, float], ...]
    priority: int = 1


@dataclass(frozen=True)
class Connection:
    """A lane-to-lane link across a node (``NAME.con.xml``)."""

    from_edge: str
    to_edge: str
    from_lane: int
    to_lane: int


@dataclass
class PlainRoad:
    """The content of a road's plain-XML sources, ready to be written."""

    name: str
    nodes: dict[str, tuple[float, float]] = field(default_factory=dict)
    edges: list[RoadEdge] = field(default_factory=list)
    connections: list[Connection] = field(default_factory=list)

    def add_edge(self, edge_id: str, from_node: str, to_node: str, alignment: Alignment,
                 s0_m: float, s1_m: float, *, lanes: int, speed_mps: float,
                 lane_width_m: float, right_edge_offset_m: float = 0.0, priority: int = 2
                 ) -> str:
        """Add the edge covering ``[s0_m, s1_m]`` of ``alignment``; return its id.

        ``right_edge_offset_m`` places the road's right edge relative to the
        alignment (positive = left), so edges with different lane counts keep
        the lanes they share in line. A node shared by two edges keeps the
        position the first of them gave it.
        """
        centre_m = right_edge_offset_m + lanes * lane_width_m / 2
        self.nodes.setdefault(from_node, alignment.pose(s0_m, centre_m)[:2])
        self.nodes.setdefault(to_node, alignment.pose(s1_m, centre_m)[:2])
        self.edges.append(RoadEdge(
            id=edge_id, from_node=from_node, to_node=to_node, lanes=lanes,
            speed_mps=speed_mps, lane_width_m=lane_width_m, priority=priority,
            shape=tuple(alignment.points(s0_m, s1_m, centre_m)),
        ))
        return edge_id

    def write(self, folder: Path) -> list[Path]:
        """Write ``NAME.nod.xml``, ``NAME.edg.xml`` (and ``NAME.con.xml``) into ``folder``."""
        folder.mkdir(parents=True, exist_ok=True)
        nodes = "".join(
            f'    <node id={quoteattr(i)} x="{x:.2f}" y="{y:.2f}" type="priority"/>\n'
            for i, (x, y) in self.nodes.items()
        )
        edges = "".join(
            f'    <edge id={quoteattr(e.id)} from={quoteattr(e.from_node)} '
            f'to={quoteattr(e.to_node)} priority="{e.priority}" numLanes="{e.lanes}" '
            f'speed="{e.speed_mps:.2f}" width="{e.lane_width_m:.2f}" spreadType="center"\n'
            f'          shape="{_shape_text(e.shape)}"/>\n'
            for e in self.edges
        )
        written = [
            _write_text(folder / f"{self.name}.nod.xml", f"<nodes>\n{nodes}</nodes>\n"),
            _write_text(folder / f"{self.name}.edg.xml", f"<edges>\n{edges}</edges>\n"),
        ]
        if self.connections:
            links = "".join(
                f'    <connection from={quoteattr(c.from_edge)} to={quoteattr(c.to_edge)} '
                f'fromLane="{c.from_lane}" toLane="{c.to_lane}"/>\n'
                for c in self.connections
            )
            written.append(_write_text(folder / f"{self.name}.con.xml",
                                       f"<connections>\n{links}</connections>\n"))
        return written


def _shape_text(points: Sequence[tuple[float, float]]) -> str:
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in points)


def _write_text(path: Path, text: str) -> Path:
    return atomic.write_text(
        path, f'<?xml version="1.0" encoding="UTF-8"?>\n<!-- lanesim plain XML -->\n{text}')
