"""Fixtures for the ``lanesim net`` tests: run the CLI in-process, make small roads."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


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
