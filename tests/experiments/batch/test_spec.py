"""Batch specs: parsing, CLI overrides, labels — and bad specs fail as one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from lanesim.cli.batch import seed_list
from lanesim.core.errors import LanesimError
from lanesim.experiments.batch import resolve
from tests.experiments.batch.batch_helpers import TINY, write_spec


def test_seed_range_overrides_and_tasks(tmp_path):
    spec_file = write_spec(tmp_path / "s.toml", scenarios=["highway3/dense"],
                           agents=["sumo", "random"], seeds={"start": 3, "count": 4},
                           episodes=2)
    spec = resolve(spec_file)
    assert spec.seeds == (3, 4, 5, 6)
    assert spec.out == Path("runs/s")
    assert len(spec.tasks()) == 1 * 2 * 4 * 2
    assert spec.ego_drivers == {"sumo": "sumo", "random": "agent"}
    assert spec.scenarios[0].overrides == TINY
    # CLI flags win over the file.
    spec = resolve(spec_file, agents=["keep_lane"], seeds=seed_list("0-2,7"), episodes=1,
                   out=tmp_path / "o")
    assert (spec.agents, spec.seeds, spec.episodes, spec.out) == (
        ("keep_lane",), (0, 1, 2, 7), 1, tmp_path / "o")
    # The tasks of one scenario and agent come together (workers keep their env).
    assert [t.agent for t in spec.tasks()] == ["keep_lane"] * 4


def test_scenario_entries_labels_and_relative_paths(tmp_path):
    own = tmp_path / "mine" / "light.toml"
    own.parent.mkdir()
    own.write_text('[network]\nname = "highway3"\n[traffic]\ndensity_veh_h_lane = 300\n')
    spec_file = write_spec(tmp_path / "specs" / "sweep.toml", agents=["sumo"], seeds=[0],
                           scenarios=[
                               {"name": "highway3/dense",
                                "overrides": {"traffic": {"density_veh_h_lane": 600}}},
                               {"name": "highway3/dense", "label": "dense-900",
                                "overrides": {"traffic": {"density_veh_h_lane": 900.0}}},
                               "../mine/light.toml"])
    spec = resolve(spec_file)
    labels = [s.label for s in spec.scenarios]
    assert labels == ["highway3/dense[traffic.density_veh_h_lane=600]", "dense-900",
                      "light"]  # a file is labelled by its stem, as `lanesim run` does
    assert spec.scenarios[1].config["traffic"]["density_veh_h_lane"] == 900.0
    # Global overrides first, the entry's own on top, per key.
    assert spec.scenarios[0].overrides["traffic"] == {"warmup_s": 10,
                                                      "density_veh_h_lane": 600}
    assert spec.scenarios[2].ref == str(own.resolve())
    assert spec.scenarios[2].config["traffic"]["density_veh_h_lane"] == 300.0


GOOD = {"scenarios": ["highway3/dense"], "agents": ["sumo"], "seeds": [0]}


@pytest.mark.parametrize(("change", "needle"), [
    ({"agents": ["sumo", "turbo"]}, "agents[1] = 'turbo': unknown agent"),
    ({"agents": ["python:no_such_module_xyz:Policy"]}, "cannot import module"),
    ({"agents": ["python:justonepart"]}, "needs a module and a factory"),
    ({"scenarios": ["highway3/nope"]}, "no such scenario"),
    ({"scenarios": ["missing.toml"]}, "no such file"),
    ({"seeds": []}, "seeds is empty"),
    ({"agents": []}, "agents is empty"),
    ({"seeds": [0, 0]}, "seeds lists 0 twice"),
    ({"seeds": {"start": 0, "cuont": 3}}, "unknown key 'seeds.cuont'"),
    ({"episodes": 0}, "episodes = 0 is out of range"),
    ({"seed": [0]}, "unknown key 'seed'"),
    ({"scenarios": [{"name": "highway3/dense", "lable": "x"}]}, "unknown key 'scenarios[0].lable'"),
    ({"scenarios": ["highway3/dense", "highway3/dense"]}, "both labelled 'highway3/dense'"),
])
def test_bad_spec_is_one_line_exit_2_no_folder(tmp_path, run_cli, change, needle):
    out = tmp_path / "out"
    spec = write_spec(tmp_path / "bad.toml", **{**GOOD, **change})
    result = run_cli("batch", spec, "--out", out)
    assert result.status == 2
    line = result.error_line()
    assert needle in line, line
    assert str(spec) in line
    assert not out.exists()


@pytest.mark.parametrize(("text", "needle"), [
    ('scenarios = ["highway3/dense"\nagents = ["sumo"]\n', "malformed TOML"),
    ('scenarios = ["highway3/dense"]\nagents = ["sumo"]\nseeds = [0]\n'
     '[overrides]\ntraffic = { densty_veh_h_lane = 900 }\n',
     "unknown key 'traffic.densty_veh_h_lane'"),
    ('scenarios = ["highway3/dense"]\nagents = ["sumo"]\nseeds = [0]\n'
     '[overrides]\nepisode = { duration_s = -5 }\n', "episode.duration_s = -5"),
    ('scenarios = ["highway3/dense"]\nagents = ["sumo"]\nseeds = [0]\noverrides = 3\n',
     "overrides must be a table of tables"),
])
def test_bad_toml_and_overrides(tmp_path, run_cli, text, needle):
    out = tmp_path / "out"
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    result = run_cli("batch", spec, "--out", out)
    assert result.status == 2
    assert needle in result.error_line()
    assert not out.exists()


def test_missing_spec_and_bad_flags(tmp_path, run_cli):
    result = run_cli("batch", tmp_path / "nope.toml", "--out", tmp_path / "out")
    assert result.status == 2 and "no such file" in result.error_line()
    spec = write_spec(tmp_path / "s.toml", **GOOD)
    result = run_cli("batch", spec, "--seeds", "3-1", "--out", tmp_path / "out")
    assert result.status == 2 and "--seeds" in result.error_line()
    result = run_cli("batch", spec, "--address", "auto", "--out", tmp_path / "out")
    assert result.status == 2 and "only the ray backend" in result.error_line()
    assert not (tmp_path / "out").exists()


def test_user_policy_without_act_is_refused(tmp_path, run_cli, faulty_on_path):
    spec = write_spec(tmp_path / "s.toml", **{**GOOD, "agents": ["python:faulty_agents:NoAct"]})
    result = run_cli("batch", spec, "--out", tmp_path / "out")
    assert result.status == 2
    assert "lacks act() or reset()" in result.error_line()
    assert not (tmp_path / "out").exists()


def test_resolve_error_names_the_file(tmp_path):
    spec = write_spec(tmp_path / "s.toml", **{**GOOD, "agents": ["nope"]})
    with pytest.raises(LanesimError) as caught:
        resolve(spec)
    assert caught.value.where == str(spec)


def test_scenario_paths_on_the_command_line_are_relative_to_the_working_folder(
        tmp_path, monkeypatch):
    (tmp_path / "mine.toml").write_text('[network]\nname = "highway3"\n')
    spec_file = write_spec(tmp_path / "specs" / "s.toml", **GOOD)
    monkeypatch.chdir(tmp_path)
    spec = resolve(spec_file, scenarios=["mine.toml"])
    assert spec.scenarios[0].label == "mine"  # the stem, as `lanesim run` labels it
    assert spec.scenarios[0].ref == str((tmp_path / "mine.toml").resolve())
