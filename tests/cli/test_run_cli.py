"""`lanesim run`: real episodes, CSV rows, a video, and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import imageio.v2 as imageio
import pandas as pd
import pytest

from lanesim.cli import main
from lanesim.env.episode import COLUMNS
from tests.roads import short_highway3_scenario


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    return short_highway3_scenario(tmp_path_factory.mktemp("scen"), 900, 30, 12)


@pytest.mark.sumo
def test_run_writes_rows_and_a_watchable_video(tmp_path, short_scenario, capsys):
    out = tmp_path / "out"
    assert main(["--quiet", "run", short_scenario, "--agent", "sumo", "--episodes", "2",
                 "--video", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "avg_speed_kmh" in printed and "episodes.csv" in printed
    df = pd.read_csv(out / "episodes.csv")
    assert list(df.columns) == COLUMNS
    assert len(df) == 2 and set(df["reason"]) == {"timeout"}
    assert (df["agent"] == "sumo").all() and df["sim_time_s"].eq(12.0).all()
    frames = imageio.mimread(out / "episode0.mp4", memtest=False)
    assert len(frames) == 25 and frames[0].shape == (320, 320, 3)  # reset + 24 decisions
    # Running again appends (the CSV is a log), it does not overwrite.
    assert main(["--quiet", "run", short_scenario, "--agent", "keep_lane", "--out",
                 str(out)]) == 0
    assert len(pd.read_csv(out / "episodes.csv")) == 3


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("lanesim: error: ")
    return err[0]


@pytest.mark.parametrize(("args", "message"), [
    (["run", "highway3/light", "--agent", "wizard"], "unknown agent"),
    (["run", "nowhere/nothing"], "no such scenario"),
    (["run", "highway3/light", "--episodes", "0"], "must be at least 1"),
    (["run", "highway3/light", "--gui", "--backend", "libsumo"], "sumo-gui runs over TraCI"),
    (["run", "highway3/light", "--agent", "sumo:extra"], "takes no argument"),
])
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        code = main([*args, "--out", str(out)])
        raise SystemExit(code)
    assert exc.value.code == 2
    assert message in one_line_error(capsys)
    assert not out.exists()


def test_console_script_reports_errors_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "lanesim", "run", "highway3/light",
                           "--agent", "wizard", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
