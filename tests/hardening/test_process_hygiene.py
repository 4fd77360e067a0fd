"""No SUMO outlives its env, and none complains on the way out.

A TraCI-backed env (the second simulation of a process) owns a SUMO child. Closing
it, dropping it unclosed, exiting the interpreter with it open, or closing it after
a command was cut short (Ctrl-C) must end that child, and SUMO must not print
``peer shutdown`` / ``Quitting (on error).``. The SB3 examples (two envs in one
process) run with neither that nor SB3's Monitor warning. Each script runs in its
own Python process, with real SUMO.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.procs import alive

pytestmark = pytest.mark.sumo

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: What SUMO prints when its TraCI socket goes away without the close command.
SUMO_COMPLAINTS = ("peer shutdown", "Quitting (on error)", "Error:")

PRELUDE = """
import gc, os, sys, gymnasium as gym, lanesim
SHORT = {"traffic": {"warmup_s": 5.0}, "episode": {"duration_s": 10.0}}
def sumo_pid(env):
    return env.unwrapped._sim._api._process.pid   # the TraCI connection's SUMO process
def running(pid):
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
"""


def run_script(tmp_path: Path, body: str, timeout_s: float = 180) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(PRELUDE + textwrap.dedent(body))
    done = subprocess.run([sys.executable, "-W", "ignore::UserWarning", str(script)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def pids(done: subprocess.CompletedProcess) -> list[int]:
    return [int(line.split()[1]) for line in done.stdout.splitlines() if line.startswith("pid ")]


def assert_sumo_said_nothing(stderr: str) -> None:
    for complaint in SUMO_COMPLAINTS:
        assert complaint not in stderr, stderr[-3000:]


def test_a_dropped_traci_env_ends_its_sumo(tmp_path):
    done = run_script(tmp_path, """
        env = gym.make("lanesim/Highway-v0", backend="traci", overrides=SHORT)
        env.reset(seed=0)
        pid, folder = sumo_pid(env), env.unwrapped._traffic._folder
        assert running(pid) and folder.is_dir()
        print("pid", pid, flush=True)
        del env
        gc.collect()
        print("after drop: running", running(pid), "route files", folder.exists())
    """)
    assert "after drop: running False route files False" in done.stdout
    assert_sumo_said_nothing(done.stderr)


def test_a_dropped_group_of_egos_ends_its_sumo(tmp_path):
    done = run_script(tmp_path, """
        from lanesim.env.vector import LanesimVectorEnv
        envs = LanesimVectorEnv(2, "highway3/dense", backend="traci", overrides=SHORT)
        envs.reset(seed=0)
        pid, folder = envs.egos._sim._api._process.pid, envs.egos._traffic._folder
        assert running(pid) and folder.is_dir()
        del envs
        gc.collect()
        print("after drop: running", running(pid), "route files", folder.exists())
    """)
    assert "after drop: running False route files False" in done.stdout
    assert_sumo_said_nothing(done.stderr)


def test_exiting_with_two_envs_open_leaves_no_sumo_and_no_complaint(tmp_path):
    # The first env takes libsumo, the second a SUMO process over TraCI; neither is closed.
    done = run_script(tmp_path, """
        first = gym.make("lanesim/Highway-v0", overrides=SHORT)
        second = gym.make("lanesim/Highway-v0", overrides=SHORT)
        first.reset(seed=0)
        second.reset(seed=1)
        for _ in range(3):
            first.step(1)
            second.step(1)
        assert second.unwrapped._sim.backend == "traci"
        print("pid", sumo_pid(second), flush=True)
    """)
    (pid,) = pids(done)
    assert not alive(pid)
    assert_sumo_said_nothing(done.stderr)


def test_closing_after_an_interrupted_command_kills_sumo_quietly(tmp_path):
    # An exception inside a TraCI call (as Ctrl-C raises it) leaves the reply unread: the
    # close command would read that stale reply. SUMO is killed instead, silently.
    done = run_script(tmp_path, """
        import signal
        class Interrupted(Exception):
            pass
        def interrupt(*_):
            raise Interrupted
        env = gym.make("lanesim/Highway-v0", backend="traci", overrides=SHORT)
        env.reset(seed=0)
        pid, api = sumo_pid(env), env.unwrapped._sim._api
        print("pid", pid, flush=True)
        signal.signal(signal.SIGALRM, interrupt)
        signal.setitimer(signal.ITIMER_REAL, 0.2)
        try:
            api.simulationStep(api.simulation.getTime() + 100_000)  # hours of traffic
            print("not interrupted")
        except Interrupted:
            print("interrupted")
        env.close()
        print("after close: running", running(pid))
    """)
    assert "interrupted" in done.stdout.splitlines()
    assert "after close: running False" in done.stdout
    assert_sumo_said_nothing(done.stderr)


@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ["sb3_ppo.py", "--quick"],
    ["sb3_dqn.py", "--obs", "sensor", "--steps", "200", "--learning-starts", "100",
     "--buffer-size", "500", "--eval-every", "100", "--eval-episodes", "1",
     "--episode-s", "10"],
], ids=["ppo", "dqn"])
def test_sb3_examples_with_two_envs_exit_without_sumo_errors_or_monitor_warnings(tmp_path, args):
    pytest.importorskip("stable_baselines3", reason="the dev extra brings stable-baselines3")
    done = subprocess.run([sys.executable, "-W", "default", str(EXAMPLES / args[0]), *args[1:],
                           "--out", str(tmp_path / "out")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "out" / "model.zip").is_file()
    assert_sumo_said_nothing(done.stderr)
    assert "Monitor" not in done.stderr, done.stderr[-3000:]
    # The one warning left is lanesim's own: the second env runs SUMO over TraCI.
    warnings = [line for line in done.stderr.splitlines() if "Warning" in line]
    assert all("SecondSimulationWarning" in line for line in warnings), warnings
