"""docs/reliability.md names tests that exist: every file, folder and test function it cites."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "reliability.md"
#: `tests/x/test_y.py::test_z`, `tests/x/`, or `…::test_z` (a test of the file cited before).
CITED = re.compile(r"`(?P<file>tests/[\w/.-]*|…)(?:::(?P<test>[\w*]+))?`")


def cited_tests() -> list[tuple[str, str | None]]:
    found, last_file = [], None
    for match in CITED.finditer(PAGE.read_text(encoding="utf-8")):
        file = match["file"]
        if file == "…":
            assert last_file, f"{match[0]} has no file cited before it"
            file = last_file
        elif file.endswith(".py"):
            last_file = file
        found.append((file, match["test"]))
    return found


def test_the_page_cites_tests():
    assert len(cited_tests()) >= 20


def test_every_cited_test_exists():
    missing = []
    for file, test in cited_tests():
        path = ROOT / file
        if not path.exists():
            missing.append(file)
            continue
        if test is None:
            continue
        names = re.findall(r"^\s*def (test_\w+)", path.read_text(encoding="utf-8"), re.M)
        pattern = re.compile(test.replace("*", r"\w*") + r"$")
        if not any(pattern.match(name) for name in names):
            missing.append(f"{file}::{test}")
    assert not missing, f"docs/reliability.md cites tests that do not exist: {missing}"
