"""Shared fixtures: the CLI run in-process, small real SUMO networks built with netconvert
into tmp folders, and the ``sumo`` marker's tripwire (a test that runs SUMO without the
marker fails, so ``make test-fast`` — ``-m "not sumo"`` — never starts a simulation)."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from lanesim import cli
from tests import sumo_tripwire
from tests.roads import build_lane_drop_road, build_straight_road

SUMO_GUARD_DIR = Path(__file__).resolve().parent / "sumo_guard"
REPO = Path(__file__).resolve().parents[1]


#: Fixtures that build networks with netconvert or run batches: a test using one runs SUMO.
SUMO_FIXTURES = frozenset({"straight_net", "lane_drop_net", "curved_net", "small_batch",
                           "highway"})


def pytest_collection_modifyitems(items):
    for item in items:
        if SUMO_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.sumo)


@pytest.fixture(autouse=True)
def _sumo_only_when_marked(request, monkeypatch, tmp_path_factory):
    """Tests not marked ``sumo`` may not start SUMO, in this process or in a child."""
    if request.node.get_closest_marker("sumo") is not None:
        yield
        return
    sumo_tripwire.install(monkeypatch)
    paths = [str(SUMO_GUARD_DIR), str(REPO), os.environ.get("PYTHONPATH", "")]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in paths if p))
    monkeypatch.setenv("LANESIM_TEST_SUMO_GUARD", "1")
    trips = tmp_path_factory.mktemp("sumo-trips") / "trips"
    monkeypatch.setenv(sumo_tripwire.TRIP_FILE_VARIABLE, str(trips))
    sumo_tripwire.tripped.clear()
    yield
    if sumo_tripwire.tripped or trips.exists():
        pytest.fail(sumo_tripwire.MESSAGE, pytrace=False)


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


@pytest.fixture(scope="session")
def straight_net(tmp_path_factory) -> Path:
    return build_straight_road(tmp_path_factory.mktemp("straight"))


@pytest.fixture(scope="session")
def lane_drop_net(tmp_path_factory) -> Path:
    return build_lane_drop_road(tmp_path_factory.mktemp("lanedrop"))


@pytest.fixture(autouse=True, scope="session")
def _warm_state_cache(tmp_path_factory):
    """Warmed-up states go to a folder of this test session, not the user's cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("LANESIM_CACHE", str(tmp_path_factory.mktemp("lanesim-cache")))
    yield
    mp.undo()
