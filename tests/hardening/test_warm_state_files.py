"""Broken warm-state slots: found, said in one line, and rebuilt (warm states are a
cache) — or, for a folder sitting where a slot's file belongs (lanesim deletes
nothing it did not write), refused in one line that says how to clear it. Never a
traceback, never a slot that fails on every run."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from lanesim.env import LanesimEnv
from lanesim.sim import warm_states
from tests.hardening.test_untrusted_xml import WARM_SCENARIO, kpi_row

pytestmark = [pytest.mark.sumo, pytest.mark.timeout(180)]


@pytest.fixture
def warmed(tmp_path, monkeypatch, run_cli) -> tuple[Path, Path, Path]:
    """(scenario, state, record) of a one-slot pool built by ``lanesim warm``."""
    monkeypatch.setenv("LANESIM_CACHE", str(tmp_path / "cache"))
    scenario = tmp_path / "warm.toml"
    scenario.write_text(WARM_SCENARIO)
    assert run_cli("warm", scenario).status == 0
    (state,) = (tmp_path / "cache").glob("warm_states/*/slot0000.xml")
    return scenario, state, state.with_suffix(".json")


def built_now(out: str) -> str:
    return out.splitlines()[2].split()[2]


def assert_healthy(run_cli, scenario: Path, state: Path, record: Path) -> None:
    """The slot is whole again: trusted by the next run, which builds nothing."""
    assert stat.S_ISREG(state.lstat().st_mode) and stat.S_ISREG(record.lstat().st_mode)
    assert json.loads(record.read_text())["slot"] == 0
    again = run_cli("warm", scenario)
    assert again.status == 0 and again.err == "", again.err
    assert built_now(again.out) == "0"


def _nested_json(record: Path, state: Path) -> str:
    record.write_text("[" * 100_000 + "]" * 100_000)
    return "nested too deep"


def _json_list(record: Path, state: Path) -> str:
    record.write_text(json.dumps([json.loads(record.read_text())]))
    return "not a JSON object"


def _not_utf8(record: Path, state: Path) -> str:
    record.write_bytes(b"\xff\xfe{}")
    return "not JSON"


def _record_fifo(record: Path, state: Path) -> str:
    record.unlink()
    os.mkfifo(record)
    return "is not a regular file"


def _state_fifo(record: Path, state: Path) -> str:
    state.unlink()
    os.mkfifo(state)
    return "is not a regular file"


def _state_symlink(record: Path, state: Path) -> str:
    target = state.with_name("elsewhere.xml")
    state.rename(target)
    state.symlink_to(target)
    return "is not a regular file"


def _record_too_large(record: Path, state: Path) -> str:
    record.write_text(json.dumps({"padding": "x" * 2000}))
    return "larger than"


DAMAGE = {"nested JSON": _nested_json, "a JSON list": _json_list, "not UTF-8": _not_utf8,
          "a FIFO for the record": _record_fifo, "a FIFO for the state": _state_fifo,
          "a symlink for the state": _state_symlink, "a huge record": _record_too_large}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_broken_slot_is_said_in_one_line_and_rebuilt(warmed, run_cli, monkeypatch, damage):
    scenario, state, record = warmed
    if damage == "a huge record":
        monkeypatch.setattr(warm_states, "MAX_RECORD_BYTES", 1024)  # "huge": small here
    said = DAMAGE[damage](record, state)
    result = run_cli("warm", scenario)
    assert result.status == 0, result.err
    (line,) = result.err.splitlines()
    assert line.startswith("lanesim: warning: ") and said in line, line
    assert line.endswith("rebuilding this warm state (a cache)")
    assert built_now(result.out) == "1"
    assert_healthy(run_cli, scenario, state, record)


@pytest.mark.parametrize("which", ["state", "record"])
def test_a_folder_where_a_slot_file_belongs_is_refused_with_how_to_clear_it(
        warmed, run_cli, which):
    scenario, state, record = warmed
    path = state if which == "state" else record
    path.unlink()
    (path / "someone's").mkdir(parents=True)
    for command in (("warm", scenario), ("--quiet", "run", scenario, "--out",
                                                path.parent.parent / "o")):
        result = run_cli(*command)
        assert result.status == 2
        line = result.error_line()
        assert line.startswith(f"lanesim: error: {path}: is a folder where lanesim keeps a "
                               "warm state"), line
        assert f"rm -r {path}" in line
    assert (path / "someone's").is_dir()  # nothing deleted
    assert not (path.parent.parent / "o").exists()
    # Cleared as the hint says, the slot is made again.
    (path / "someone's").rmdir()
    path.rmdir()
    result = run_cli("warm", scenario)
    assert result.status == 0 and result.err == "" and built_now(result.out) == "1"
    assert_healthy(run_cli, scenario, state, record)


def test_an_env_rebuilds_a_broken_record_and_drives_the_same_episode(warmed, run_cli, capsys):
    scenario, state, record = warmed
    with LanesimEnv(scenario, ego_driver="sumo") as env:
        expected = kpi_row(env, 0)
    record.write_text("{" * 50_000)
    capsys.readouterr()
    with LanesimEnv(scenario, ego_driver="sumo") as env:
        assert kpi_row(env, 0) == expected
        assert kpi_row(env, 0) == expected  # trusted now: no second warning
    (line,) = capsys.readouterr().err.splitlines()
    assert "is not a warm-state record" in line


def test_a_state_sumo_refuses_is_rebuilt_with_traci(warmed):
    """Well-formed XML, a record that matches, but an attribute SUMO's schema does not
    know: the SUMO process TraCI starts refuses it (libsumo loads it). The refusal used
    to show only at the first command after the start, so the slot was never rebuilt."""
    backend = "traci"
    scenario, state, record = warmed
    with LanesimEnv(scenario, ego_driver="sumo", backend=backend) as env:
        expected = kpi_row(env, 0)
    good = state.read_text()
    state.write_text(good.replace("<vehicle ", '<vehicle bogus="1" ', 1))
    meta = json.loads(record.read_text())
    meta["sha256"] = warm_states._sha256(state)
    record.write_text(json.dumps(meta))
    with LanesimEnv(scenario, ego_driver="sumo", backend=backend) as env:
        assert kpi_row(env, 0) == expected
    assert 'bogus="1"' not in state.read_text()
