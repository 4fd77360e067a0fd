"""``net new`` folder permissions; ``net build`` naming a stale exported ``.con.xml``."""

from __future__ import annotations

import os
import stat

import pytest

pytestmark = pytest.mark.sumo  # every test here runs SUMO


def test_net_new_folder_has_normal_permissions(run_cli, tmp_path):
    out = tmp_path / "road"
    assert run_cli("net", "new", "highway", "--length-m", "800", "--out", out).status == 0
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~umask


def test_build_after_an_edit_that_conflicts_with_the_exported_connections(run_cli, tmp_path):
    road = tmp_path / "r"
    assert run_cli("net", "new", "highway", "--lanes", "3", "--length-m", "1500",
                   "--curve-radius-m", "400", "--out", road).status == 0
    assert run_cli("net", "export-plain", road / "r.net.xml").status == 0
    edges = road / "r.edg.xml"
    edges.write_text(edges.read_text().replace('numLanes="3"', 'numLanes="2"'))
    result = run_cli("net", "build", road)
    assert result.status == 2
    line = result.error_line()
    assert "r.con.xml is the likely cause" in line and "builds without it" in line
    # Following the hint works: without the stale connections the road builds.
    (road / "r.con.xml").unlink()
    assert run_cli("net", "build", road).status == 0
