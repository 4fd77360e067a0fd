"""What a batch says about an episode that timed out, and the bounds of time and seeds.

A timed-out episode is killed with its worker and not run again (it would hang
the same way): the messages say it ran once, not "failed 2 times … attempt 2 of
2". ``--episode-timeout`` and the spec's ``episode_timeout_s`` have an upper
bound (an absurd one overflowed the OS's wait timer); ``run`` and ``eval`` cap
``--seed`` as ``batch``, ``warm`` and ``detect`` do (SUMO's seed is 32-bit).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec

HERE = Path(__file__).resolve().parent
FAULTY = HERE.parent / "experiments" / "batch"
SLEEPER = "python:stuck_agents:SleepOnSeed"
RAISER = "python:faulty_agents:RaiseOnSeed"


@pytest.fixture
def policies_on_path(monkeypatch, tmp_path) -> Path:
    markers = tmp_path / "markers"
    markers.mkdir()
    for folder in (HERE, FAULTY):
        monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", f"{HERE}:{FAULTY}")
    monkeypatch.setenv("LANESIM_TEST_MARKERS", str(markers))
    for name in ("stuck_agents", "faulty_agents"):
        sys.modules.pop(name, None)
    return markers


# -- 8. a timed-out episode ran once, and the messages say so ------------------------


@pytest.mark.sumo
@pytest.mark.slow
def test_a_timed_out_episode_is_said_to_have_run_once(tmp_path, run_cli, policies_on_path):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"],
                      agents=[SLEEPER, RAISER], seeds=[0, 1])
    out = tmp_path / "out"
    # 40 s covers a normal tiny episode's set-up on a busy machine (at load 7, with Ray,
    # 15 s did not); the stuck one never ends.
    result = run_cli("--quiet", "batch", spec, "--workers", "2", "--episode-timeout", "40",
                     "--out", out)
    assert result.status == 1
    lines = result.err.strip().splitlines()
    assert lines[0] == (f"lanesim: 1 episode failed 2 times, 1 episode failed once and was "
                        f"not retried (rows with reason=error; details in {out / 'errors.log'}):")
    assert f"  highway3/light / {SLEEPER} / seed 1 / episode 0: timed out after 40 s (the " \
           "episode was killed with its worker) (ran once, not retried: an episode past its " \
           "time limit is not run again)" in lines
    assert any(line.startswith(f"  highway3/light / {RAISER} / seed 1 / episode 0: "
                               "RuntimeError") and "not retried" not in line for line in lines)
    log = (out / "errors.log").read_text()
    assert log.count(f"{SLEEPER} / seed 1 / episode 0, attempt 1, not retried (an episode "
                     "past its time limit is not run again): timed out after 40 s") == 1
    assert f"{SLEEPER} / seed 1 / episode 0, attempt 2" not in log
    assert log.count(f"{RAISER} / seed 1 / episode 0, attempt 2 of 2") == 1
    assert len(list(policies_on_path.iterdir())) == 1  # the stuck episode started once
    assert len(keys_of(read_rows(out))) == 4


# -- 9. the time limit has an upper bound --------------------------------------------


@pytest.mark.parametrize("value", ["1e308", "864001", "-1", "inf"])
def test_an_absurd_episode_timeout_is_one_line(tmp_path, run_cli, value):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=[0])
    result = run_cli("batch", spec, "--episode-timeout", value, "--out", tmp_path / "out")
    assert result.status == 2
    line = result.error_line()
    assert line.startswith("lanesim: error: batch: argument --episode-timeout: ")
    assert "inf" in line if value == "inf" else "ten days" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["1e308", "864001.0"])
def test_an_absurd_episode_timeout_in_a_spec_is_one_line(tmp_path, run_cli, value):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'scenarios = ["highway3/light"]\nagents = ["sumo"]\nseeds = [0]\n'
                    f"episode_timeout_s = {value}\n")
    result = run_cli("batch", spec, "--out", tmp_path / "out")
    assert result.status == 2
    line = result.error_line()
    assert line.startswith(f"lanesim: error: {spec}: episode_timeout_s = ")
    assert "out of range (episode_timeout_s must be >= 0 and <= 864000)" in line
    assert not (tmp_path / "out").exists()


def test_the_longest_default_limit_is_within_the_bound():
    from lanesim.experiments.batch.spec import MAX_EPISODE_TIMEOUT_S, default_timeout_s

    longest = {"episode": {"duration_s": 36000.0}, "traffic": {"warmup_s": 3600.0}}
    assert default_timeout_s(longest) <= MAX_EPISODE_TIMEOUT_S < 2**31 / 1000


# -- 10. run and eval cap --seed -------------------------------------------------------


@pytest.mark.parametrize("command", ["run", "eval"])
@pytest.mark.parametrize("seed", ["2000001", "99999999999"])
def test_run_and_eval_cap_the_seed(tmp_path, run_cli, command, seed):
    from lanesim.experiments.batch.spec import MAX_SEED

    result = run_cli(command, "highway3/light", "--seed", seed, "--out", tmp_path / "out")
    assert result.status == 2
    assert result.error_line() == (f"lanesim: error: {command}: argument --seed: '{seed}': "
                                   f"seeds go up to {MAX_SEED} (see 'lanesim {command} --help')")
    assert not (tmp_path / "out").exists()
