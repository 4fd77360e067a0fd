"""Fixtures for the renderer: a curved road with a junction, built with netconvert."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from lanesim.sumo import netconvert

#: The curve's radius and centre: it starts at (0, 0) heading east and turns left.
CURVE_RADIUS_M = 120.0


def build_curved_road(folder: Path, lanes: int = 3, lane_width_m: float = 3.2) -> Path:
    """Edge 'arc' (a quarter circle, east → north) then edge 'north' (straight, 250 m)."""
    folder.mkdir(parents=True, exist_ok=True)
    r = CURVE_RADIUS_M
    arc = [(r * math.sin(a), r - r * math.cos(a))
           for a in (math.pi / 2 * k / 24 for k in range(25))]
    shape = " ".join(f"{x:.3f},{y:.3f}" for x, y in arc)
    (folder / "c.nod.xml").write_text(
        f'<nodes><node id="a" x="0" y="0"/><node id="b" x="{r}" y="{r}"/>'
        f'<node id="c" x="{r}" y="{r + 250}"/></nodes>')
    (folder / "c.edg.xml").write_text(
        f'<edges><edge id="arc" from="a" to="b" numLanes="{lanes}" speed="30" '
        f'width="{lane_width_m}" shape="{shape}"/>'
        f'<edge id="north" from="b" to="c" numLanes="{lanes}" speed="30" '
        f'width="{lane_width_m}"/></edges>')
    net = folder / "c.net.xml"
    netconvert(["-n", str(folder / "c.nod.xml"), "-e", str(folder / "c.edg.xml"),
                "-o", str(net)], "test curved road")
    return net


@pytest.fixture(scope="session")
def curved_net(tmp_path_factory) -> Path:
    return build_curved_road(tmp_path_factory.mktemp("curved"))
