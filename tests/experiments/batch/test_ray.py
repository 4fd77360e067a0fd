"""The Ray backend for real (a local ``ray.init(num_cpus=2)``): the same rows as local."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from tests.experiments.batch.batch_helpers import read_rows

pytest.importorskip("ray")

# Everything but the wall-clock time must agree, row for row.
NOT_COMPARED = ["wall_time_s"]


def test_ray_rows_equal_local_rows(small_batch, tmp_path, run_cli):
    out = tmp_path / "ray"
    result = run_cli("--quiet", "batch", small_batch.spec, "--backend", "ray", "--workers", "2",
                     "--out", out)
    assert result.status == 0, result.err
    assert "to run on ray with 2 workers" in result.out

    import ray

    assert not ray.is_initialized()  # the batch started its own Ray and shut it down
    key = ["scenario", "agent", "seed", "episode"]
    local = read_rows(small_batch.out).drop(columns=NOT_COMPARED).sort_values(key)
    remote = read_rows(out).drop(columns=NOT_COMPARED).sort_values(key)
    pd.testing.assert_frame_equal(local.reset_index(drop=True), remote.reset_index(drop=True))
    record = json.loads((out / "manifest.json").read_text())
    assert record["backend"] == "ray" and record["status"] == "complete"
    assert "ray" in record["versions"]["packages"]
