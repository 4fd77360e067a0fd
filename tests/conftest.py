"""Shared fixtures: the CLI run in-process, and small real SUMO networks built with
netconvert into tmp folders."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from lanesim import cli
from tests.roads import build_lane_drop_road, build_straight_road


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
