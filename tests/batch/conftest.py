"""Fixtures for the batch tests: the CLI in-process, one shared small batch, faulty agents."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from batch_helpers import HERE, SMALL, write_spec

from lanesim import cli


@dataclass
class CliResult:
    status: int
    out: str
    err: str

    def error_line(self) -> str:
        lines = self.err.strip().splitlines()
        assert len(lines) == 1, f"expected one stderr line, got {lines!r}"
        assert lines[0].startswith("lanesim: error: "), lines[0]
        return lines[0]


@pytest.fixture
def run_cli(capsys) -> Callable[..., CliResult]:
    """``lanesim.cli.main(args)`` in-process, with status, stdout and stderr."""

    def run(*args) -> CliResult:
        capsys.readouterr()
        try:
            status = cli.main([str(a) for a in args])
        except SystemExit as stop:
            status = int(stop.code or 0)
        captured = capsys.readouterr()
        return CliResult(status, captured.out, captured.err)

    return run


@dataclass
class SmallBatch:
    spec: Path
    out: Path

    def copy_to(self, folder: Path) -> Path:
        shutil.copytree(self.out, folder)
        return folder


@pytest.fixture(scope="session")
def small_batch(tmp_path_factory) -> SmallBatch:
    """2 scenarios × 2 agents × 3 seeds, run once on the local backend with 2 workers."""
    root = tmp_path_factory.mktemp("small")
    spec = write_spec(root / "small.toml", **SMALL)
    out = root / "out"
    status = cli.main(["--quiet", "batch", str(spec), "--workers", "2", "--out", str(out)])
    assert status == 0
    return SmallBatch(spec, out)


@pytest.fixture
def faulty_on_path(monkeypatch):
    """Put tests/batch on sys.path (spawned workers inherit it) and PYTHONPATH."""
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", str(HERE))
    sys.modules.pop("faulty_agents", None)
