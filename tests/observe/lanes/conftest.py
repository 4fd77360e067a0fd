"""The bundled roads (and their renderers) for the lane detection tests; egos come from
:mod:`tests.scene`."""

from __future__ import annotations

import pytest

from lanesim.observe.render import BirdsEyeRenderer
from lanesim.sim.network import RoadNetwork
from lanesim.sim.roads import bundled_net_path


@pytest.fixture(scope="session")
def highway3() -> RoadNetwork:
    return RoadNetwork(bundled_net_path("highway3"))


@pytest.fixture(scope="session")
def curved() -> RoadNetwork:
    return RoadNetwork(bundled_net_path("highway4_curved"))


@pytest.fixture(scope="session")
def lanedrop() -> RoadNetwork:
    return RoadNetwork(bundled_net_path("lanedrop"))


@pytest.fixture(scope="session")
def highway3_renderer(highway3) -> BirdsEyeRenderer:
    return BirdsEyeRenderer(highway3)
