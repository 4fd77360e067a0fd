"""``episodes.csv`` files that are not what lanesim wrote: refused at their line.

A half row (what a full disk left before appends were whole), a number that is not
one, a binary file, an unterminated quote: ``lanesim report`` used to count the
half row silently or fail with UnicodeDecodeError / AttributeError; now each is
one line naming the file and the line, and nothing is written. A run resuming into
such a folder is refused the same way.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from lanesim import cli
from tests.roads import short_highway3_scenario


@pytest.fixture(scope="module")
def real_rows(tmp_path_factory) -> Path:
    """A folder with the episodes.csv of two real episodes."""
    root = tmp_path_factory.mktemp("rows")
    scenario = short_highway3_scenario(root, 400, 10, 5)
    out = root / "out"
    assert cli.main(["--quiet", "run", scenario, "--agent", "keep_lane", "--episodes", "2",
                     "--out", str(out)]) == 0
    return out


def _copy(real_rows: Path, folder: Path) -> Path:
    shutil.copytree(real_rows, folder)
    return folder / "episodes.csv"


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True)


def _half_row_last(lines):
    return [*lines, b",".join(lines[1].split(b",")[:17])]  # 17 of the fields, no line end


def _half_row_inside(lines):
    return [lines[0], b",".join(lines[1].split(b",")[:17]) + b"\r\n", *lines[2:]]


def _not_a_number(lines):
    fields = lines[2].split(b",")
    fields[6] = b"fast"  # avg_speed_kmh
    return [*lines[:2], b",".join(fields)]


def _open_quote(lines):
    return [*lines, b'road,keep_lane,0,2,0,"never closed,1,2\r\n']


def _latin1(lines):
    return [*lines[:2], lines[2].replace(b"keep_lane", b"caf\xe9")]


CASES = {
    "half row last": (_half_row_last, 4, "17 fields, the header has"),
    "half row inside": (_half_row_inside, 2, "17 fields, the header has"),
    "not a number": (_not_a_number, 3, "avg_speed_kmh = 'fast' is not a number"),
    "unterminated quote": (_open_quote, 4, "a quoted field that never closes"),
    "latin-1 bytes": (_latin1, 3, "bytes that are not UTF-8 text"),
}


@pytest.mark.sumo
@pytest.mark.parametrize("case", list(CASES))
def test_report_refuses_a_bad_row_at_its_line(real_rows, tmp_path, run_cli, case):
    change, line, what = CASES[case]
    path = _copy(real_rows, tmp_path / "folder")
    path.write_bytes(b"".join(change(_lines(path))))
    result = run_cli("report", path.parent)
    assert result.status == 2
    assert result.error_line().startswith(f"lanesim: error: {path}:{line}: {what}")
    assert sorted(p.name for p in path.parent.iterdir()) == [".lanesim-batch.lock",
                                                             "episodes.csv", "manifest.json"]


@pytest.mark.sumo
def test_report_on_a_binary_file(real_rows, tmp_path, run_cli):
    path = _copy(real_rows, tmp_path / "folder")
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256)))
    result = run_cli("report", path.parent)
    assert result.status == 2
    assert result.error_line().startswith(f"lanesim: error: {path}:3: a NUL byte: this is "
                                          "not a text CSV file")


@pytest.mark.sumo
def test_resuming_into_a_folder_with_a_bad_row_is_refused(real_rows, tmp_path, run_cli):
    path = _copy(real_rows, tmp_path / "folder")
    path.write_bytes(b"".join(_half_row_inside(_lines(path))))
    before = path.read_bytes()
    scenario = short_highway3_scenario(tmp_path, 400, 10, 5)
    result = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--episodes", "3",
                     "--out", path.parent)
    assert result.status == 2
    assert result.error_line().startswith(f"lanesim: error: {path}:2: 17 fields")
    assert path.read_bytes() == before


@pytest.mark.sumo
def test_a_half_written_last_row_is_dropped_by_a_resuming_run(real_rows, tmp_path, run_cli):
    path = _copy(real_rows, tmp_path / "folder")
    path.write_bytes(b"".join(_half_row_last(_lines(path))))
    scenario = short_highway3_scenario(tmp_path, 400, 10, 5)
    result = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--episodes", "3",
                     "--out", path.parent)
    assert result.status == 0, result.err
    assert f"dropped a half-written last line of {path}" in result.out
    assert len(_lines(path)) == 4  # header, the two rows, the third episode's
    assert run_cli("report", path.parent).status == 0
