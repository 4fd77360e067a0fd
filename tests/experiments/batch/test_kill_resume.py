"""SIGKILL a real ``lanesim batch`` halfway, rerun it: every expected row exactly once."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.experiments.batch.batch_helpers import keys_of, read_rows, write_spec
from tests.procs import alive, children

pytestmark = pytest.mark.sumo  # every test here runs SUMO

SCENARIOS = ["highway3/dense", "onramp/default"]
AGENTS = ["sumo", "random"]
SEEDS = list(range(6))
OVERRIDES = {"episode": {"duration_s": 30}, "traffic": {"warmup_s": 10},
             "observation": {"image": False, "sensor": False}}


def _rows_written(path: Path) -> int:
    try:
        return max(0, path.read_text().count("\n") - 1)
    except OSError:
        return 0


def test_sigkill_halfway_then_resume(tmp_path):
    spec = write_spec(tmp_path / "kill.toml", scenarios=SCENARIOS, agents=AGENTS, seeds=SEEDS,
                      overrides=OVERRIDES)
    out = tmp_path / "out"
    total = len(SCENARIOS) * len(AGENTS) * len(SEEDS)
    command = [sys.executable, "-m", "lanesim", "--quiet", "batch", str(spec), "--workers", "2",
               "--out", str(out)]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while _rows_written(out / "episodes.csv") < total // 3:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the batch wrote too few rows"
            time.sleep(0.01)
        workers = children(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    killed_at = _rows_written(out / "episodes.csv")
    print(f"killed after {killed_at} of {total} rows")
    assert total // 3 <= killed_at < total, "not killed halfway"
    assert workers, "the batch had no worker processes"
    # Orphaned workers see their pipe close and leave after at most one episode.
    deadline = time.monotonic() + 30
    while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(pid) for pid in workers)

    rerun = subprocess.run(command, capture_output=True, text=True, timeout=300,
                           env={**os.environ})
    assert rerun.returncode == 0, rerun.stderr
    done_before = int(rerun.stdout.split(" done already")[0].rsplit(" ", 1)[1])
    assert done_before >= killed_at
    rows = read_rows(out)
    expected = sorted((s, a, seed, 0) for s in SCENARIOS for a in AGENTS for seed in SEEDS)
    assert keys_of(rows) == expected  # every row, exactly once
    assert (rows["reason"] != "error").all()
