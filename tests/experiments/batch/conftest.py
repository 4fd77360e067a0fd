"""Fixtures for the batch tests: the CLI in-process, one shared small batch, faulty agents."""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from lanesim import cli
from tests.experiments.batch.batch_helpers import HERE, SMALL, write_spec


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
    """Put tests/experiments/batch on sys.path (spawned workers inherit it) and PYTHONPATH."""
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("PYTHONPATH", str(HERE))
    sys.modules.pop("faulty_agents", None)
