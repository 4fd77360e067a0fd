"""Roads from parameters to a checked ``.net.xml``: generate, build, export, check.

A road starts as SUMO plain XML (``NAME.nod.xml``, ``NAME.edg.xml`` and optionally
``NAME.con.xml``), either generated here from a few parameters or written and
edited by the user, and becomes a ``NAME.net.xml`` through netconvert. One
module per step:

- :mod:`~lanesim.sim.roads.geometry` — alignments: straights and arcs
  (:class:`Piece`, :class:`Alignment`);
- :mod:`~lanesim.sim.roads.plain` — plain-XML sources (:class:`PlainRoad`,
  :class:`RoadEdge`, :class:`Connection`);
- :mod:`~lanesim.sim.roads.highway` — the ``net new highway`` generator
  (:class:`HighwaySpec`, :func:`highway_road`);
- :mod:`~lanesim.sim.roads.build` — netconvert both ways with build records
  (:func:`build`, :func:`export_plain`) and the load check (:func:`check`);
- :mod:`~lanesim.core.bundled` — the roads in ``lanesim/data/networks``
  (:func:`bundled_net_path`, :func:`resolve_net`).

Every public name is also importable from ``lanesim.sim.roads``.
"""

from lanesim.core.bundled import bundled_names, bundled_net_path, resolve_net
from lanesim.sim.roads.build import (
    BUILD_RECORD,
    NETCONVERT_OPTIONS,
    SOURCE_KINDS,
    BuildResult,
    build,
    check,
    export_plain,
    read_record,
    sha256_file,
)
from lanesim.sim.roads.geometry import ARC_STEP_DEG, ARC_STEP_M, Alignment, Piece
from lanesim.sim.roads.highway import (
    MAX_CURVE_RADIUS_M,
    MAX_CURVES,
    MAX_EDGE_LENGTH_M,
    MAX_HIGHWAY_LENGTH_M,
    HighwaySpec,
    check_name,
    highway_road,
    split_stations,
)
from lanesim.sim.roads.plain import Connection, PlainRoad, RoadEdge

__all__ = [
    "ARC_STEP_DEG", "ARC_STEP_M", "BUILD_RECORD", "MAX_CURVES", "MAX_CURVE_RADIUS_M",
    "MAX_EDGE_LENGTH_M", "MAX_HIGHWAY_LENGTH_M", "NETCONVERT_OPTIONS", "SOURCE_KINDS",
    "Alignment", "BuildResult", "Connection", "HighwaySpec", "Piece", "PlainRoad", "RoadEdge",
    "build", "bundled_names", "bundled_net_path", "check", "check_name", "export_plain",
    "highway_road", "read_record", "resolve_net", "sha256_file", "split_stations",
]
