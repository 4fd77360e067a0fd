"""Failing episodes: retried once, then a reason=error row; the batch goes on, exit 1.

One user policy raises on seed 1, another kills its worker process (as a SUMO
segfault would) on seed 1; both come from ``faulty_agents`` through
``python:MODULE:FACTORY`` agent specs, imported again by the spawned workers.
"""

from __future__ import annotations

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec
from tests.experiments.batch.faulty_agents import FAILING_SEED, MESSAGE

AGENTS = ["random", "python:faulty_agents:RaiseOnSeed", "python:faulty_agents:ExitOnSeed"]


@pytest.mark.slow
def test_failing_episodes_are_recorded_and_the_batch_goes_on(tmp_path, run_cli,
                                                             faulty_on_path):
    spec = write_spec(tmp_path / "faulty.toml", scenarios=["highway3/dense"], agents=AGENTS,
                      seeds=[0, 1, 2])
    out = tmp_path / "out"
    result = run_cli("--quiet", "batch", spec, "--workers", "2", "--out", out)
    assert result.status == 1
    assert "2 episodes failed 2 times" in result.err
    assert f"highway3/dense / {AGENTS[1]} / seed {FAILING_SEED} / episode 0: RuntimeError: " \
           f"{MESSAGE}" in result.err
    assert f"{AGENTS[2]} / seed {FAILING_SEED} / episode 0: worker process died (exit " \
           f"code 3)" in result.err

    rows = read_rows(out)
    expected = sorted(("highway3/dense", a, s, 0) for a in AGENTS for s in (0, 1, 2))
    assert keys_of(rows) == expected  # every row, each once
    errors = rows[rows["reason"] == "error"]
    assert sorted(errors["agent"]) == sorted(AGENTS[1:])
    assert (errors["seed"] == FAILING_SEED).all()
    raised = errors[errors["agent"] == AGENTS[1]].iloc[0]
    assert raised["message"] == f"RuntimeError: {MESSAGE}"
    assert (rows.loc[rows["reason"] != "error", "message"].isna()).all()
    log = (out / "errors.log").read_text()
    assert log.count("attempt 1 of 2") == 2 and log.count("attempt 2 of 2") == 2
    assert "Traceback" in log and "faulty_agents.py" in log

    summary = read_summary(out)
    assert summary.loc[AGENTS[1], "errors"] == 1 and summary.loc[AGENTS[1], "episodes"] == 2
    assert summary.loc["random", "errors"] == 0 and summary.loc["random", "episodes"] == 3

    # A rerun tries the failed episodes again and still holds one row per episode.
    again = run_cli("--quiet", "batch", spec, "--workers", "2", "--out", out)
    assert again.status == 1
    assert "7 done already, 2 to run" in again.out
    rows = read_rows(out)
    assert keys_of(rows) == expected
    assert (rows["reason"] == "error").sum() == 2


def read_summary(out):
    import pandas as pd

    return pd.read_csv(out / "summary.csv").set_index("agent")
