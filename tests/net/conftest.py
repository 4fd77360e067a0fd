"""Fixtures for the ``lanesim net`` tests: run the CLI in-process, make small roads."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from lanesim import cli


@dataclass
class CliResult:
    status: int
    out: str
    err: str

    def error_line(self) -> str:
        """The single stderr line a failed command must print."""
        lines = self.err.splitlines()
        assert len(lines) == 1, f"expected one stderr line, got {lines!r}"
        assert lines[0].startswith("lanesim: error: "), lines[0]
        return lines[0]


@pytest.fixture
def run_cli(capsys) -> Callable[..., CliResult]:
    """Call ``lanesim.cli.main(args)`` and capture its status, stdout and stderr."""

    def run(*args: str | Path) -> CliResult:
        capsys.readouterr()
        try:
            status = cli.main([str(a) for a in args])
        except SystemExit as stop:  # argparse usage errors
            status = int(stop.code or 0)
        captured = capsys.readouterr()
        return CliResult(status, captured.out, captured.err)

    return run


@pytest.fixture
def highway(tmp_path, run_cli) -> Path:
    """A fresh 3-lane, 1.2 km highway folder made by ``lanesim net new``."""
    out = tmp_path / "hw"
    result = run_cli("net", "new", "highway", "--lanes", "3", "--length-m", "1200", "--out", out)
    assert result.status == 0, result.err
    return out


@pytest.fixture
def plain_road() -> Callable[[Path, str, float, int], None]:
    """Write hand-made plain XML for a straight one-edge road ``road`` into a folder."""
    return _write_plain_road


def _write_plain_road(folder: Path, name: str, length_m: float, lanes: int) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.nod.xml").write_text(
        f'<nodes>\n  <node id="a" x="0" y="0"/>\n  <node id="b" x="{length_m}" y="0"/>\n</nodes>\n')
    (folder / f"{name}.edg.xml").write_text(
        f'<edges>\n  <edge id="road" from="a" to="b" numLanes="{lanes}" speed="30"/>\n</edges>\n')
