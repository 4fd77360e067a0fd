"""Roads from parameters to a checked ``.net.xml``: generate, build, export, check.

A road starts as SUMO plain XML (``NAME.nod.xml``, ``NAME.edg.xml`` and optionally
``NAME.con.xml``), either generated here from a few parameters (lanes, length,
curve radii, speed limit) or written and edited by the user. :func:`build` runs
netconvert on those sources and records a content hash of the sources and of the
built ``NAME.net.xml`` in ``build.json`` next to them, so that a later build can
tell a network saved from netedit (its hash no longer matches) from one lanesim
built, and refuses to overwrite it unless forced. :func:`export_plain` goes the
other way, regenerating the sources from an edited network, and :func:`check`
tells whether SUMO loads a network and lanesim can drive on it. Bundled roads
live in the ``sumo_nets`` data package (:func:`bundled_net_path`). All SUMO
tools run through :mod:`lanesim.sumo.binaries`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shlex
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from xml.sax.saxutils import quoteattr

from lanesim import atomic
from lanesim.errors import LanesimError, SumoError
from lanesim.network import RoadNetwork, check_xml
from lanesim.sumo import binaries

#: Name of the build record written next to a built network.
BUILD_RECORD = "build.json"
#: Options every build uses. No U-turns on a motorway; keeping the coordinates as
#: written (no shift to the origin) makes export-plain → build a round trip.
NETCONVERT_OPTIONS = ("--no-turnarounds", "true", "--offset.disable-normalization", "true")
#: Plain-XML source kinds and the netconvert option that reads each.
SOURCE_KINDS = {
    "nod": "--node-files",
    "edg": "--edge-files",
    "con": "--connection-files",
    "tll": "--tllogic-files",
    "typ": "--type-files",
}
#: Upper limits of ``net new highway``: far beyond any study road, well short of
#: a netconvert run that fills the disk or memory.
MAX_HIGHWAY_LENGTH_M = 100_000.0
MAX_CURVES = 50
MAX_CURVE_RADIUS_M = 100_000.0
#: Generated edges are at most this long, so a scenario can name where to start.
MAX_EDGE_LENGTH_M = 1000.0
#: Arcs are sampled at least this finely (degrees of turn, metres of arc), which
#: keeps every lane within a few centimetres of the true circle.
ARC_STEP_DEG = 1.5
ARC_STEP_M = 10.0

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
# netconvert stamps the wall-clock time into its header comment; dropping it
# keeps a rebuild from the same sources byte-identical (committed networks).
_STAMP_RE = re.compile(r"<!-- generated on \S+ by ")


# --------------------------------------------------------------------------- geometry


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
    """A road's reference line: pieces joined with matching headings (no kinks)."""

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


# --------------------------------------------------------------------------- plain XML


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


# --------------------------------------------------------------------------- highways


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


# --------------------------------------------------------------------------- build


@dataclass(frozen=True)
class BuildResult:
    net_path: Path
    rebuilt: bool
    """False when sources and network already matched the build record."""


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _find_sources(target: Path) -> tuple[Path, str, dict[str, Path]]:
    """Folder, road name and ``{kind: path}`` of the plain XML that ``target`` names."""
    if not target.exists():
        raise LanesimError(target, "no such file or folder", "check the path")
    if target.is_dir():
        folder = target
        edge_files = sorted(folder.glob("*.edg.xml"))
        if not edge_files:
            raise LanesimError(folder, "no plain-XML edge file (*.edg.xml) here",
                               "create one with 'lanesim net new highway' or "
                               "'lanesim net export-plain FILE.net.xml'")
        if len(edge_files) > 1:
            listed = ", ".join(p.name for p in edge_files)
            raise LanesimError(folder, f"several edge files ({listed})",
                               "keep one road per folder, or name one: "
                               "'lanesim net build FOLDER/NAME.edg.xml'")
        name = edge_files[0].name.removesuffix(".edg.xml")
    else:
        folder = target.parent
        name = _road_name(target)
    sources = {kind: folder / f"{name}.{kind}.xml" for kind in SOURCE_KINDS}
    sources = {kind: path for kind, path in sources.items() if path.is_file()}
    for kind in ("nod", "edg"):
        if kind not in sources:
            raise LanesimError(folder / f"{name}.{kind}.xml", "no such file",
                               "a road needs both NAME.nod.xml and NAME.edg.xml")
    return folder, name, sources


def _road_name(path: Path) -> str:
    for suffix in (".net.xml", *(f".{kind}.xml" for kind in SOURCE_KINDS)):
        if path.name.endswith(suffix):
            return path.name.removesuffix(suffix)
    raise LanesimError(path, "not a SUMO network or plain-XML file",
                       "expected NAME.net.xml, NAME.nod.xml, NAME.edg.xml or NAME.con.xml")


def read_record(folder: Path) -> dict | None:
    """The build record in ``folder``, or None if there is none (or it is unreadable)."""
    path = folder / BUILD_RECORD
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def _write_record(folder: Path, net_path: Path, sources: dict[str, Path], built_with: str
                  ) -> None:
    record = {
        "net": net_path.name,
        "net_sha256": sha256_file(net_path),
        "sources": {p.name: sha256_file(p) for p in sorted(sources.values())},
        "netconvert_options": list(NETCONVERT_OPTIONS),
        "built_with": built_with,
    }
    atomic.write_text(folder / BUILD_RECORD, json.dumps(record, indent=2) + "\n")


def _unstamp(path: Path) -> str:
    """Drop netconvert's timestamp from ``path``; return the tool and version it names."""
    text = path.read_text(encoding="utf-8")
    head, sep, rest = text.partition("\n-->")
    head = _STAMP_RE.sub("<!-- generated by ", head, count=1)
    path.write_text(head + sep + rest, encoding="utf-8")
    found = re.search(r"generated by (.+)", head)
    return found.group(1).strip() if found else "netconvert"


def build(target: str | Path, force: bool = False) -> BuildResult:
    """Build ``NAME.net.xml`` from the plain XML in a folder (or next to a named file).

    Refuses (LanesimError) to overwrite a network whose content no longer matches
    the build record, e.g. one saved from netedit, unless ``force``. Skips the
    build when sources and network are unchanged since the last one.
    """
    folder, name, sources = _find_sources(Path(target))
    for path in sources.values():
        check_xml(path)
    net_path = folder / f"{name}.net.xml"
    record = read_record(folder)
    if net_path.exists() and not force:
        net_hash = sha256_file(net_path)
        export = f"lanesim net export-plain {shlex.quote(str(net_path))}"
        rebuild = f"lanesim net build {shlex.quote(str(folder))} --force"
        if record is None or record.get("net") != net_path.name:
            raise LanesimError(net_path, "exists but was not built by lanesim from these sources",
                               f"run '{export}' to rebuild its sources, "
                               f"or '{rebuild}' to overwrite it")
        if record.get("net_sha256") != net_hash:
            raise LanesimError(net_path, "changed since it was built (saved from netedit?)",
                               f"run '{export}' to keep the changes, "
                               f"or '{rebuild}' to overwrite them")
        unchanged = record.get("sources") == {p.name: sha256_file(p) for p in sources.values()}
        if unchanged and record.get("netconvert_options") == list(NETCONVERT_OPTIONS):
            return BuildResult(net_path, rebuilt=False)

    # netconvert runs in a scratch folder on copies named as in the real one, so
    # the header it writes is the same wherever the road lives, and a failed build
    # leaves the old network untouched.
    with tempfile.TemporaryDirectory(dir=folder, prefix=".lanesim-build-") as scratch:
        scratch_dir = Path(scratch)
        args = []
        for kind, path in sources.items():
            shutil.copyfile(path, scratch_dir / path.name)
            args += [SOURCE_KINDS[kind], path.name]
        try:
            binaries.netconvert([*args, *NETCONVERT_OPTIONS, "--output-file", net_path.name],
                                where=str(folder), cwd=scratch_dir)
        except SumoError as err:
            raise _connections_hint(err, sources, scratch_dir, net_path.name) from None
        built_with = _unstamp(scratch_dir / net_path.name)
        os.replace(scratch_dir / net_path.name, net_path)
    _write_record(folder, net_path, sources, built_with)
    return BuildResult(net_path, rebuilt=True)


def _connections_hint(err: SumoError, sources: dict[str, Path], scratch_dir: Path,
                      net_name: str) -> SumoError:
    """Name the ``.con.xml`` when it is what breaks the build.

    ``net export-plain`` writes every connection down; after the edges or nodes are
    edited they can name lanes or edges that are gone, and netconvert's message names
    no file. A second try without the connections tells whether they are the cause.
    """
    con = sources.get("con")
    if con is None:
        return err
    args = []
    for kind, path in sources.items():
        if kind != "con":
            args += [SOURCE_KINDS[kind], path.name]
    try:
        binaries.netconvert([*args, *NETCONVERT_OPTIONS, "--output-file", f"probe-{net_name}"],
                            where="probe", cwd=scratch_dir)
    except SumoError:
        return SumoError(err.where, err.what, f"fix the file SUMO names; {con.name} (from "
                         "'net export-plain') may also no longer match the edited edges")
    return SumoError(err.where, err.what,
                     f"{con.name} is the likely cause: the road builds without it, so its "
                     "connections no longer match the edited edges or nodes; fix them, or "
                     f"delete {con.name} to let netconvert choose the connections")


def export_plain(net_xml: str | Path) -> list[Path]:
    """Regenerate ``NAME.{nod,edg,con,tll}.xml`` from ``NAME.net.xml`` next to it.

    Afterwards the build record accepts the network as it is, so ``build``
    continues from the edited road. Returns the source files written.
    """
    net_path = Path(net_xml)
    check_xml(net_path)
    if not net_path.name.endswith(".net.xml"):
        raise LanesimError(net_path, "not a SUMO network file", "expected NAME.net.xml")
    folder, name = net_path.parent, _road_name(net_path)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".lanesim-export-") as scratch:
        scratch_dir = Path(scratch)
        shutil.copyfile(net_path, scratch_dir / net_path.name)
        binaries.netconvert(["--sumo-net-file", net_path.name, "--plain-output-prefix", name,
                             *NETCONVERT_OPTIONS], where=str(net_path), cwd=scratch_dir)
        written: dict[str, Path] = {}
        for kind in SOURCE_KINDS:
            produced = scratch_dir / f"{name}.{kind}.xml"
            if produced.is_file():
                _unstamp(produced)
                written[kind] = folder / produced.name
                os.replace(produced, written[kind])
    # The exported set describes the whole network: an older source of a kind
    # netconvert did not write this time would contradict it.
    for kind in SOURCE_KINDS.keys() - written.keys():
        (folder / f"{name}.{kind}.xml").unlink(missing_ok=True)
    _write_record(folder, net_path, written, built_with="export-plain")
    return sorted(written.values())


# --------------------------------------------------------------------------- check


def check(net_xml: str | Path) -> dict:
    """Check a network: well-formed XML, SUMO loads it, a usable route exists.

    Raises a LanesimError naming the first problem (line and column for XML,
    SUMO's own message for load errors); returns :meth:`RoadNetwork.summary`.
    """
    net_path = Path(net_xml)
    check_xml(net_path)
    binaries.check_loads(net_path)
    network = RoadNetwork(net_path)
    network.check_usable()
    return network.summary()


# --------------------------------------------------------------------------- bundled roads


def _bundled_root() -> Path:
    return Path(str(resources.files("sumo_nets")))


def bundled_names() -> list[str]:
    """Names of the roads shipped in ``sumo_nets`` (folders holding ``NAME/NAME.net.xml``)."""
    root = _bundled_root()
    return sorted(p.name for p in root.iterdir()
                  if p.is_dir() and (p / f"{p.name}.net.xml").is_file())


def bundled_net_path(name: str) -> Path:
    """``sumo_nets/<name>/<name>.net.xml``; a LanesimError lists the names if unknown."""
    names = bundled_names()
    if name not in names:
        raise LanesimError(name, "no bundled road by that name",
                           f"bundled roads: {', '.join(names) or 'none'}")
    return _bundled_root() / name / f"{name}.net.xml"


def resolve_net(name_or_path: str | Path) -> Path:
    """A ``.net.xml`` named by path, by a folder holding one, or by a bundled road's name."""
    path = Path(name_or_path)
    if path.is_dir():
        nets = sorted(path.glob("*.net.xml"))
        if len(nets) != 1:
            found = "none" if not nets else ", ".join(p.name for p in nets)
            raise LanesimError(path, f"expected one *.net.xml in the folder, found {found}",
                               "name the file, or build one with 'lanesim net build'")
        return nets[0]
    if path.exists() or path.suffix == ".xml" or os.sep in str(name_or_path):
        if not path.is_file():
            raise LanesimError(path, "no such file", "check the path")
        return path
    return bundled_net_path(str(name_or_path))
