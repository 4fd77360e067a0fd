"""Every reward term and KPI of a real episode reaches ``episodes.csv``; unknown columns fail."""

from __future__ import annotations

import csv
import math

import pytest

from lanesim.env import LanesimEnv
from lanesim.env.episode import COLUMNS, run_episode
from lanesim.env.rewards import TERMS
from lanesim.experiments.episode_log import EpisodeLog
from lanesim.observe.lanes.monitor import KPI_COLUMNS as LANE_DETECTION_COLUMNS
from tests.roads import short_highway3_scenario


class _Idle:
    name = "idle"

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs, info) -> int:
        return 1  # IDLE


@pytest.mark.sumo
def test_every_reward_term_and_kpi_of_an_episode_is_a_filled_csv_column(tmp_path):
    scenario = short_highway3_scenario(tmp_path, 900, 20, 4)
    with LanesimEnv(scenario, overrides={"observation": {"lane_detection": True}}) as env:
        row = run_episode(env, _Idle(), seed=3, episode=0)
    assert {f"reward_{t}" for t in TERMS} | set(LANE_DETECTION_COLUMNS) <= set(row)
    log = EpisodeLog(tmp_path / "episodes.csv")
    log.append([row])
    with log.path.open(newline="") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == COLUMNS
        (written,) = list(reader)
    # Every column of an episode that ran is filled; only the error message is empty.
    # min_ego_gap_m is a group's: empty when one ego drives
    assert [c for c in COLUMNS if written[c] == ""] == ["min_ego_gap_m", "message"]
    assert set(row) == set(COLUMNS)
    for key, value in row.items():
        if isinstance(value, float) and math.isfinite(value):
            assert float(written[key]) == pytest.approx(value, rel=1e-12), key
        elif not isinstance(value, float):
            assert written[key] == str(value), key
    # The terms add up to the return.
    assert sum(row[f"reward_{t}"] for t in TERMS) == pytest.approx(row["return"])


def test_a_row_with_an_unknown_column_is_refused_and_nothing_is_written(tmp_path):
    log = EpisodeLog(tmp_path / "episodes.csv")
    row = dict.fromkeys(COLUMNS, "") | {"reward_new_term": 1.0}
    with pytest.raises(ValueError, match="reward_new_term"):
        log.append([row])
    assert not log.path.exists()
