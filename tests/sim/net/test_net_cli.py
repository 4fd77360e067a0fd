"""End-to-end tests of ``lanesim net``: real files, real netconvert and SUMO."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lanesim.sim import roads


@pytest.mark.sumo
def test_new_then_check_round_trip(tmp_path, run_cli):
    out = tmp_path / "roads" / "curvy"  # the parent folder is created too
    made = run_cli("net", "new", "highway", "--lanes", "3", "--length-m", "2500",
                   "--curve-radius-m", "500", "--out", out)
    assert made.status == 0, made.err
    assert sorted(p.name for p in out.iterdir()) == [
        "build.json", "curvy.edg.xml", "curvy.net.xml", "curvy.nod.xml"]
    assert made.err == ""

    checked = run_cli("net", "check", out / "curvy.net.xml")
    assert checked.status == 0, checked.err
    assert checked.out.startswith(f"ok: {out / 'curvy.net.xml'}: SUMO loads it")
    assert "3 per edge" in checked.out
    assert not list(tmp_path.glob("roads/.lanesim-*")), "scratch folder left behind"


def test_edited_lane_count_is_rebuilt(highway, run_cli):
    before = run_cli("net", "info", highway / "hw.net.xml")
    assert before.status == 0
    assert "lanes         3 per edge" in before.out

    edges = highway / "hw.edg.xml"
    edges.write_text(edges.read_text().replace('numLanes="3"', 'numLanes="4"'))
    built = run_cli("net", "build", highway)
    assert built.status == 0, built.err
    assert built.out.startswith("built ")

    after = run_cli("net", "info", highway)  # a folder with one network works too
    assert "lanes         4 per edge" in after.out
    assert after.out.count("\n") == before.out.count("\n")

    again = run_cli("net", "build", highway)
    assert again.status == 0
    assert again.out.startswith("up to date: ")


def test_build_refuses_a_hand_changed_network_unless_forced(highway, run_cli):
    net = highway / "hw.net.xml"
    built_text = net.read_text()
    net.write_text(built_text.replace('speed="36.10"', 'speed="30.00"'))  # as netedit would
    refused = run_cli("net", "build", highway)
    assert refused.status == 2
    line = refused.error_line()
    assert "changed since it was built" in line
    assert "export-plain" in line and "--force" in line
    assert 'speed="30.00"' in net.read_text(), "the edited network must be left alone"

    forced = run_cli("net", "build", highway, "--force")
    assert forced.status == 0, forced.err
    assert net.read_text() == built_text


def test_build_refuses_a_network_it_did_not_build(highway, run_cli):
    (highway / roads.BUILD_RECORD).unlink()
    refused = run_cli("net", "build", highway)
    assert refused.status == 2
    assert "not built by lanesim" in refused.error_line()


def test_export_plain_regenerates_sources(highway, run_cli):
    net = highway / "hw.net.xml"
    net.write_text(net.read_text().replace('speed="36.10"', 'speed="30.00"'))
    for source in highway.glob("*.nod.xml"):
        source.unlink()
    (highway / "hw.edg.xml").unlink()

    exported = run_cli("net", "export-plain", net)
    assert exported.status == 0, exported.err
    assert (highway / "hw.nod.xml").is_file()
    assert 'speed="30.00"' in (highway / "hw.edg.xml").read_text()
    assert not list(highway.glob(".lanesim-*")) and not list(highway.glob("*.netccfg"))
    record = json.loads((highway / roads.BUILD_RECORD).read_text())
    assert record["net_sha256"] == roads.sha256_file(net)
    assert "hw.edg.xml" in record["sources"]

    # The edited network is now the accepted one: build neither refuses nor rebuilds,
    # and a forced rebuild from the exported sources keeps the edit.
    assert run_cli("net", "build", highway).out.startswith("up to date: ")
    assert run_cli("net", "build", highway, "--force").status == 0
    assert 'speed="30.00"' in net.read_text()
    assert run_cli("net", "check", net).status == 0


def test_edit_without_a_display_prints_the_command(highway, run_cli, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    result = run_cli("net", "edit", highway / "hw.net.xml")
    assert result.status == 0
    first, command = result.out.splitlines()
    assert first.startswith("no display here")
    assert "netedit" in command
    assert command.endswith(f"--sumo-net-file {(highway / 'hw.net.xml').resolve()}")


# --------------------------------------------------------------------------- bad input


def _assert_one_error(result, *fragments: str) -> str:
    assert result.status == 2, (result.out, result.err)
    line = result.error_line()
    for fragment in fragments:
        assert fragment in line, line
    return line


def test_check_missing_file(tmp_path, run_cli):
    _assert_one_error(run_cli("net", "check", tmp_path / "nope.net.xml"), "no such file")


def test_check_malformed_xml_names_line_and_column(tmp_path, run_cli):
    bad = tmp_path / "bad.net.xml"
    bad.write_text('<?xml version="1.0"?>\n<net>\n  <edge id="a" <lane/>\n</net>\n')
    _assert_one_error(run_cli("net", "check", bad), f"{bad}:3:", "malformed XML")


def test_check_network_sumo_refuses_shows_sumos_message(highway, run_cli):
    net = highway / "hw.net.xml"
    net.write_text(net.read_text().replace('<connection from="e0"', '<connection from="zz"', 1))
    _assert_one_error(run_cli("net", "check", net), "Unknown from-edge 'zz'")


def test_build_malformed_edges_file_names_it(highway, run_cli):
    edges = highway / "hw.edg.xml"
    net_before = (highway / "hw.net.xml").read_bytes()
    edges.write_text(edges.read_text().replace("</edges>", "</edgez>"))
    _assert_one_error(run_cli("net", "build", highway), f"{edges}:", "malformed XML")
    assert (highway / "hw.net.xml").read_bytes() == net_before
    assert not list(highway.glob(".lanesim-*"))


def test_build_netconvert_failure_shows_its_message(highway, run_cli):
    edges = highway / "hw.edg.xml"
    edges.write_text(edges.read_text().replace('from="n0"', 'from="nowhere"'))
    _assert_one_error(run_cli("net", "build", highway), "netconvert failed", "nowhere")
    assert not list(highway.glob(".lanesim-*"))


def test_build_folder_without_sources(tmp_path, run_cli):
    _assert_one_error(run_cli("net", "build", tmp_path), "no plain-XML edge file")


@pytest.mark.sumo
@pytest.mark.parametrize(("length_m", "lanes", "what"), [
    (100, 3, "longest drivable route is 100 m"),
    (1000, 1, "no drivable route has two or more lanes"),
])
def test_check_network_without_usable_route(tmp_path, run_cli, plain_road, length_m, lanes,
                                            what):
    folder = tmp_path / "short"
    plain_road(folder, "short", length_m, lanes)
    assert run_cli("net", "build", folder).status == 0
    _assert_one_error(run_cli("net", "check", folder / "short.net.xml"), what)


@pytest.mark.sumo
@pytest.mark.parametrize(("args", "what"), [
    (["--lanes", "0"], "net new highway: lanes = 0 is out of range (lanes must be >= 1 and <= 8)"),
    (["--lanes", "9"], "lanes = 9 is out of range"),
    (["--lanes", "three"], "invalid int value"),
    (["--length-m", "150"], "length_m = 150.0 is out of range (length_m must be >= 200"),
    (["--curve-radius-m", "0"], "curve_radii_m[0] = 0.0 is out of range (curve_radii_m must "
                                "be > 0"),
    (["--curve-radius-m", "500", "--curve-radius-m", "-400"], "curve_radii_m[1] = -400.0"),
    (["--curve-radius-m", "10"], "too tight"),
    (["--speed-mps", "0"], "speed_mps = 0.0 is out of range"),
    (["--lanes", "1"], "no drivable route has two or more lanes"),
    (["--length-m", "300"], "longest drivable route is 300 m"),
    (["--name", "a b"], "not usable in file names"),
])
def test_new_rejects_bad_parameters_and_leaves_nothing(tmp_path, run_cli, args, what):
    out = tmp_path / "new"
    result = run_cli("net", "new", "highway", "--length-m", "1000", *args, "--out", out)
    _assert_one_error(result, what)
    assert list(tmp_path.iterdir()) == [], "a failed 'net new' must leave nothing behind"


def test_new_refuses_a_non_empty_out_folder(tmp_path, run_cli):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    _assert_one_error(run_cli("net", "new", "highway", "--out", out), "not an empty folder")
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_unknown_bundled_name_lists_the_known_ones(run_cli):
    line = _assert_one_error(run_cli("net", "info", "no_such_road"), "no bundled road")
    assert "highway3" in line and "lanedrop" in line


# --------------------------------------------------------------------------- console script


def _console_script() -> Path:
    return Path(sys.executable).with_name("lanesim")


def test_console_script_info_and_error(tmp_path):
    script = _console_script()
    ok = subprocess.run([script, "net", "info", "highway3"], capture_output=True, text=True,
                        timeout=120, check=False)
    assert ok.returncode == 0, ok.stderr
    assert "highway3.net.xml" in ok.stdout and "e0 e1 e2 e3 e4 e5" in ok.stdout

    bad = subprocess.run([script, "net", "check", tmp_path / "missing.net.xml"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and bad.stderr.startswith("lanesim: error: ")
    assert "Traceback" not in bad.stderr
