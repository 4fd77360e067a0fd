"""Fixtures for the renderer: a curved road with a junction, built with netconvert."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tests.roads import build_road

#: The curve's radius and centre: it starts at (0, 0) heading east and turns left.
CURVE_RADIUS_M = 120.0


def build_curved_road(folder: Path, lanes: int = 3, lane_width_m: float = 3.2) -> Path:
    """Edge 'arc' (a quarter circle, east → north) then edge 'north' (straight, 250 m)."""
    r = CURVE_RADIUS_M
    arc = [(r * math.sin(a), r - r * math.cos(a))
           for a in (math.pi / 2 * k / 24 for k in range(25))]
    shape = " ".join(f"{x:.3f},{y:.3f}" for x, y in arc)
    return build_road(
        folder, "c", f'<node id="a" x="0" y="0"/><node id="b" x="{r}" y="{r}"/>'
        f'<node id="c" x="{r}" y="{r + 250}"/>',
        f'<edge id="arc" from="a" to="b" numLanes="{lanes}" speed="30" '
        f'width="{lane_width_m}" shape="{shape}"/>'
        f'<edge id="north" from="b" to="c" numLanes="{lanes}" speed="30" '
        f'width="{lane_width_m}"/>')


@pytest.fixture(scope="session")
def curved_net(tmp_path_factory) -> Path:
    return build_curved_road(tmp_path_factory.mktemp("curved"))
