"""Scenario files: bundled ones load, bad ones fail with the file and key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from lanesim.cli import main
from lanesim.core.bundled import bundled_scenarios
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import load_scenario
from lanesim.sim.network import RoadNetwork
from lanesim.sim.traffic import ego_route, write_route_file


def test_every_bundled_scenario_loads_and_writes_traffic(tmp_path):
    names = bundled_scenarios()
    assert {"highway3/dense", "highway3/light", "highway4_curved/default", "onramp/default",
            "lanedrop/default"} <= set(names)
    for name in names:
        sc = load_scenario(name)
        net = RoadNetwork(sc.network_file)
        route = ego_route(sc, net)
        assert net.route_length_m(route) >= 3000
        rou = write_route_file(sc, net, tmp_path)
        text = rou.read_text()
        assert "<flow" in text and 'id="ego"' in text


def test_onramp_ramp_gets_its_own_demand(tmp_path):
    sc = load_scenario("onramp/default")
    net = RoadNetwork(sc.network_file)
    text = write_route_file(sc, net, tmp_path).read_text()
    # 600 veh/h on the 1-lane ramp, 1000 veh/h/lane × 3 on the main road.
    assert "exp(0.166667)" in text and "exp(0.833333)" in text


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("body", "message"), [
    ('[network]\nname = "highway3"\n[traffic]\ndensty_veh_h_lane = 3\n',
     "unknown key 'traffic.densty_veh_h_lane' (did you mean 'density_veh_h_lane'?)"),
    ('[network]\nname = "highway3"\n[traffic]\ndensity_veh_h_lane = -5\n',
     "traffic.density_veh_h_lane = -5.0 is out of range"),
    ('[network]\nname = "highway3"\n[ego]\nsafety = "maybe"\n',
     "ego.safety = 'maybe' is not allowed"),
    ('[network]\nname = "highway3"\n[episode]\nduration_s = "long"\n',
     "episode.duration_s = 'long' is not a number"),
    ('[network]\nname = "nowhere"\n', "no bundled road by that name"),
    ('[network]\npath = "missing.net.xml"\n', "no such file"),
    ('[network]\nname = "highway3"\n[weather]\nrain = true\n', "unknown section '[weather]'"),
    ('[network\nname = "highway3"\n', "malformed TOML"),
    ('[network]\nname = "highway3"\n[[traffic.vehicle_types]]\nid = "car"\nshare = 0.5\n',
     "shares add up to 0.5"),
    ('[network]\nname = "highway3"\n[ego]\nstart_lane = "middle"\n',
     "ego.start_lane = 'middle' is not allowed"),
])
def test_bad_scenarios_name_file_and_key(tmp_path, body, message):
    path = write(tmp_path, body)
    with pytest.raises(LanesimError) as err:
        load_scenario(path)
    assert message in str(err.value)
    assert str(path) in str(err.value) or "nowhere" in str(err.value)


def test_user_network_path_is_relative_to_the_scenario(tmp_path, straight_net):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "road.net.xml").write_bytes(straight_net.read_bytes())
    sc = load_scenario(write(folder, '[network]\npath = "road.net.xml"\n'))
    assert sc.network_file == (folder / "road.net.xml").resolve()


def test_cli_reports_bad_scenario_in_one_line(tmp_path, capsys):
    path = write(tmp_path, '[network]\nname = "highway3"\n[ego]\nmax_speed_mps = 0\n')
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("lanesim: error: ")
    assert "ego.max_speed_mps = 0.0 is out of range" in err[0]
    assert not (tmp_path / "out").exists()
