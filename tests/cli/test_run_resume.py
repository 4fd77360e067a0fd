"""``lanesim run`` into a folder that holds the same rows skips them; ``report`` warns
about duplicate keys."""

from __future__ import annotations

import pandas as pd
import pytest

from tests.roads import short_highway3_scenario


@pytest.mark.sumo
def test_run_again_skips_finished_episodes_and_report_warns_on_duplicates(run_cli, tmp_path):
    scenario = short_highway3_scenario(tmp_path, 800, 20, 8)
    out = tmp_path / "out"
    first = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--episodes", "2",
                    "--out", out)
    assert first.status == 0, first.err
    again = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--episodes", "3",
                    "--out", out)
    assert again.status == 0, again.err
    assert "skipping 2 episode(s) already in" in again.out
    df = pd.read_csv(out / "episodes.csv")
    assert sorted(df["episode"]) == [0, 1, 2]  # episode 2 is new; 0 and 1 not repeated
    assert not df.duplicated(["scenario", "agent", "seed", "episode"]).any()

    clean = run_cli("report", out)
    assert clean.status == 0 and "warning" not in clean.err
    lines = (out / "episodes.csv").read_text().splitlines(keepends=True)
    (out / "episodes.csv").write_text("".join(lines + [lines[1]]))  # a copied row
    warned = run_cli("report", out)
    assert warned.status == 0
    assert "1 row(s) repeating a (scenario, agent, seed, episode, ego) key" in warned.err


@pytest.mark.sumo
def test_the_same_scenario_file_gets_the_same_label_in_run_and_batch(run_cli, tmp_path,
                                                                      monkeypatch):
    from lanesim.experiments.batch.spec import resolve

    scenario = short_highway3_scenario(tmp_path, 800, 20, 5)  # tmp_path/short.toml
    spec = tmp_path / "specs" / "b.toml"
    spec.parent.mkdir()
    spec.write_text('scenarios = ["../short.toml"]\nagents = ["keep_lane"]\nseeds = [0]\n')
    monkeypatch.chdir(tmp_path)
    for spelling in ("short.toml", "./short.toml", scenario):
        out = tmp_path / f"out{abs(hash(str(spelling)))}"
        assert run_cli("--quiet", "run", spelling, "--agent", "keep_lane", "--out",
                       out).status == 0
        assert set(pd.read_csv(out / "episodes.csv")["scenario"]) == {"short"}
    assert [s.label for s in resolve(spec).scenarios] == ["short"]


def test_a_folder_written_with_other_columns_is_refused_untouched(run_cli, tmp_path):
    """Rows appended under an older header would land in the wrong columns."""
    from lanesim.env.episode import COLUMNS

    scenario = short_highway3_scenario(tmp_path, 800, 20, 8)
    out = tmp_path / "out"
    out.mkdir()
    old = [c for c in COLUMNS if c != "reward_headway"]  # as lanesim wrote it before
    (out / "episodes.csv").write_text(",".join(old) + "\n")
    before = (out / "episodes.csv").read_bytes()
    result = run_cli("--quiet", "run", scenario, "--agent", "keep_lane", "--episodes", "1",
                     "--out", out)
    assert result.status == 2
    assert result.err.strip().count("\n") == 0
    assert result.err.startswith("lanesim: error: ")
    assert "written with other columns (lacks reward_headway)" in result.err
    assert "fresh --out" in result.err
    assert (out / "episodes.csv").read_bytes() == before
