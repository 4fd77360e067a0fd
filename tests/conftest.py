"""Shared fixtures: the CLI run in-process, and small real SUMO networks built with
netconvert into tmp folders."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from lanesim import cli
from lanesim.sumo import netconvert


@dataclass
class CliResult:
    status: int
    out: str
    err: str

    def error_line(self) -> str:
        """The single stderr line a failed command must print."""
        lines = self.err.strip().splitlines()
        assert len(lines) == 1, f"expected one stderr line, got {lines!r}"
        assert lines[0].startswith("lanesim: error: "), lines[0]
        return lines[0]


@pytest.fixture
def run_cli(capsys) -> Callable[..., CliResult]:
    """Call ``lanesim.cli.main(args)`` in-process; capture status, stdout and stderr."""

    def run(*args: str | Path) -> CliResult:
        capsys.readouterr()
        try:
            status = cli.main([str(a) for a in args])
        except SystemExit as stop:  # argparse usage errors
            status = int(stop.code or 0)
        captured = capsys.readouterr()
        return CliResult(status, captured.out, captured.err)

    return run


def build_straight_road(folder: Path, lanes: int = 3, length_m: float = 2000.0,
                        speed_mps: float = 30.0, lane_width_m: float = 3.2) -> Path:
    """A straight one-edge road 'e' from x=0 to x=length_m (heading east)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "r.nod.xml").write_text(
        f'<nodes><node id="a" x="0" y="0"/><node id="b" x="{length_m}" y="0"/></nodes>')
    (folder / "r.edg.xml").write_text(
        f'<edges><edge id="e" from="a" to="b" numLanes="{lanes}" speed="{speed_mps}" '
        f'width="{lane_width_m}"/></edges>')
    net = folder / "r.net.xml"
    netconvert(["-n", str(folder / "r.nod.xml"), "-e", str(folder / "r.edg.xml"),
                "-o", str(net)], "test road")
    return net


@pytest.fixture(scope="session")
def straight_net(tmp_path_factory) -> Path:
    return build_straight_road(tmp_path_factory.mktemp("straight"))


def build_lane_drop_road(folder: Path) -> Path:
    """Edge 'a' (4 lanes, 1 km) joins edge 'b' (3 lanes, 1 km) heading east."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "d.nod.xml").write_text(
        '<nodes><node id="n0" x="0" y="0"/><node id="n1" x="1000" y="0"/>'
        '<node id="n2" x="2000" y="0"/></nodes>')
    (folder / "d.edg.xml").write_text(
        '<edges><edge id="a" from="n0" to="n1" numLanes="4" speed="30" width="3.2"/>'
        '<edge id="b" from="n1" to="n2" numLanes="3" speed="30" width="3.2"/></edges>')
    net = folder / "d.net.xml"
    netconvert(["-n", str(folder / "d.nod.xml"), "-e", str(folder / "d.edg.xml"),
                "-o", str(net)], "test road")
    return net


@pytest.fixture(scope="session")
def lane_drop_net(tmp_path_factory) -> Path:
    return build_lane_drop_road(tmp_path_factory.mktemp("lanedrop"))
