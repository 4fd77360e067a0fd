"""The layer contract: imports run one way (cli → experiments → agents → env → observe →
sim → core), there is no import circle anywhere, and the contract really fails on an
upward import (checked on a copy of the package with one planted)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import grimp

REPO = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, capture_output=True,
                          text=True, timeout=300,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(cwd)})


def test_the_layer_contract_holds():
    result = lint_imports(REPO)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Contracts: 2 kept, 0 broken." in result.stdout


def test_the_contract_fails_when_a_lower_layer_imports_a_higher_one(tmp_path):
    shutil.copytree(REPO / "lanesim", tmp_path / "lanesim",
                    ignore=shutil.ignore_patterns("__pycache__", "networks", "checkpoints"))
    shutil.copy(REPO / "pyproject.toml", tmp_path)
    window = tmp_path / "lanesim" / "sim" / "window.py"
    window.write_text(window.read_text() + "\nfrom lanesim.env.kpi import KpiTracker  # upward\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert "BROKEN" in result.stdout
    assert "lanesim.sim is not allowed to import lanesim.env" in result.stdout
    assert "lanesim.sim.window -> lanesim.env.kpi" in result.stdout


def test_no_module_takes_part_in_an_import_circle():
    # Every import counts here, those inside functions and under TYPE_CHECKING too.
    graph = grimp.build_graph("lanesim")
    circles = []
    for module in sorted(graph.modules):
        for imported in graph.find_modules_directly_imported_by(module):
            if graph.chain_exists(importer=imported, imported=module):
                circles.append(f"{module} -> {imported} -> … -> {module}")
    assert circles == []
