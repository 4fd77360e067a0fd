"""The one atomic write: unique temporary names, the old file kept on failure."""

from __future__ import annotations

import os

import pytest

from lanesim.core import atomic
from lanesim.experiments.batch import manifest


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "summary.csv"
    atomic.write_text(target, "old\n")
    with pytest.raises(RuntimeError), atomic.atomic_open(target) as f:
        f.write("half of the new")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.csv"]


def test_two_writers_of_one_file_never_share_a_temporary(tmp_path):
    # The old writers used a fixed '.manifest.json.part': a second process truncated
    # the first one's half-written file. Here each writer has its own.
    target = tmp_path / "manifest.json"
    with atomic.atomic_path(target) as first, atomic.atomic_path(target) as second:
        assert first != second and first.parent == second.parent == tmp_path
        first.write_text('{"writer": 1}')
        second.write_text('{"writer": 2}')
    assert target.read_text() == '{"writer": 1}'  # the outer one renamed last, whole
    assert [p.name for p in tmp_path.iterdir()] == ["manifest.json"]


def test_the_result_has_ordinary_permissions_and_keeps_its_suffix(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic.atomic_path(tmp_path / "plot.png") as tmp:
            assert tmp.suffix == ".png"  # writers that pick the format by suffix
            tmp.write_bytes(b"png")
    finally:
        os.umask(old)
    assert (tmp_path / "plot.png").stat().st_mode & 0o777 == 0o644


def test_the_manifest_is_written_through_it(tmp_path):
    manifest.write(tmp_path, {"status": "running"})
    with pytest.raises(ValueError):  # not JSON (nan): the write fails half-way
        manifest.write(tmp_path, {"status": "complete", "bad": float("nan")})
    assert manifest.read(tmp_path) == {"status": "running"}
    assert [p.name for p in tmp_path.iterdir()] == ["manifest.json"]
