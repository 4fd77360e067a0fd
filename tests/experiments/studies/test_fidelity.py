"""The fidelity guard's statistics on hand-computed numbers (lanesim.experiments.fidelity)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from lanesim.experiments.fidelity import (
    TrafficProbe,
    lane_shares,
    paired,
    per_seed,
    vehicles_within,
)
from lanesim.sim.sumo import EgoState, Neighbours, Snapshot

T2 = 4.30265273  # t(0.975, 2)


def test_paired_relative_difference_and_t_interval():
    # differences 1, 2, 3: mean 2, sd 1, half-width t(0.975, 2)/√3; reference mean 20
    p = paired([10, 20, 30], [11, 22, 33], relative=True)
    half = T2 / math.sqrt(3)
    assert (p.n, p.reference_mean, p.candidate_mean) == (3, 20, 22)
    assert p.estimate == pytest.approx(0.1)
    assert (p.ci_low, p.ci_high) == pytest.approx(((2 - half) / 20, (2 + half) / 20))
    assert p.passes(0.1) and not p.passes(0.099)
    assert p.note(0.1) == "not resolved at this n"  # half-width 0.124 > 0.1
    assert p.note(half / 20 + 1e-9) == ""


def test_paired_absolute_drops_seeds_missing_on_either_side():
    p = paired([50.0, math.nan, 40.0, 30.0, 60.0], [48.0, 10.0, 41.0, math.nan, 57.0],
               relative=False)
    # pairs (50, 48), (40, 41), (60, 57): differences -2, 1, -3, mean -4/3, sd √(13/3)
    half = T2 * math.sqrt(13 / 3) / math.sqrt(3)
    assert (p.n, p.reference_mean, p.candidate_mean) == pytest.approx((3, 50, 146 / 3))
    assert p.estimate == pytest.approx(-4 / 3)
    assert (p.ci_low, p.ci_high) == pytest.approx((-4 / 3 - half, -4 / 3 + half))
    wholly_above = paired([1.0, 2.0, 3.0], [11.0, 12.5, 13.0], relative=False)  # CI [9.4, 10.9]
    assert not wholly_above.passes(5) and wholly_above.note(5) == "fails beyond the CI"


def test_paired_zero_reference():
    same = paired([0, 0], [0, 0], relative=True)
    assert same.estimate == 0 and same.passes(0.1) and same.note(0.1) == ""
    assert not paired([0, 0], [1, 0], relative=True).passes(0.1)
    assert paired([], [], relative=True).n == 0


def test_vehicles_within_uses_centre_distance():
    centres = np.array([[100.0, 0.0], [0.0, -100.0], [60.0, 80.1], [-70.0, 0.0]])
    assert vehicles_within((0.0, 0.0), centres).tolist() == [True, True, False, True]
    assert vehicles_within((0.0, 0.0), np.zeros((0, 2))).tolist() == []


def test_lane_shares_pool_counts():
    assert lane_shares(Counter({0: 6, 1: 3, 2: 1}), range(3)) == {0: 0.6, 1: 0.3, 2: 0.1}
    assert all(math.isnan(v) for v in lane_shares(Counter(), range(2)).values())


def _snapshot(ego_y_m: float) -> Snapshot:
    ego = EgoState(x_m=0.0, y_m=ego_y_m, angle_deg=0.0, speed_mps=30.0, length_m=4.0,
                   width_m=1.8, lane_index=1, lane_id="e_1", road_id="e", lane_pos_m=0.0,
                   lateral_offset_m=0.0, odometer_m=0.0, leader_id=None, leader_gap_m=-1.0)
    # heading north, so a centre is 'length / 2' south of the front; the ego's centre is y - 2
    fronts = np.array([[0.0, 50.0], [3.2, -96.0], [-3.2, 30.0], [0.0, 120.0]])
    lengths = np.array([12.0, 12.0, 4.5, 12.0])
    return Snapshot(time_s=0.0, ego=ego, neighbours=Neighbours(
        ids=("a", "b", "c", "d"), front_xy_m=fronts, angle_deg=np.zeros(4),
        speed_mps=np.zeros(4), length_m=lengths, width_m=np.full(4, 2.0),
        lane_index=np.array([1, 2, 0, 1]), lane_pos_m=np.zeros(4), road_ids=("e",) * 4,
        type_ids=("truck", "truck", "car", "truck")))


class _FakeEnv:
    def __init__(self) -> None:
        self.snapshot = None

    @property
    def unwrapped(self):
        return self


def test_probe_counts_near_vehicles_and_pools_truck_lanes():
    env = _FakeEnv()
    probe = TrafficProbe(env, "sumo")
    env.snapshot = _snapshot(2.0)  # ego centre (0, 0): a at 44 m, b at 102.05 m, c, d at 114 m
    assert probe.act(None) == 1
    env.snapshot = _snapshot(20.0)  # ego centre (0, 18): a, b (at 120 m: no), c, d (96 m)
    probe.act(None)
    row = probe.measures()
    assert row["vehicles_within_100m"] == pytest.approx((2 + 3) / 2)
    # trucks near: a (lane 1) twice, d (lane 1) once
    assert row["truck_samples"] == 3 and row["truck_share_lane1"] == 1.0
    assert row["truck_share_lane0"] == 0.0 and "truck_share_lane2" not in row


def test_per_seed_orders_by_seed_and_fills_unseen_lanes():
    rows = [{"agent": "sumo", "seed": 2, "reason": "timeout", "truck_samples": 4,
             "truck_share_lane0": 0.25},
            {"agent": "sumo", "seed": 1, "reason": "timeout", "truck_samples": 0},
            {"agent": "sumo", "seed": 3, "reason": "error"}]
    assert per_seed(rows, "sumo", "truck_share_lane0", [1, 2, 3])[1] == 0.25
    lane2 = per_seed(rows, "sumo", "truck_share_lane2", [1, 2, 3])
    assert math.isnan(lane2[0]) and lane2[1] == 0.0 and math.isnan(lane2[2])


def test_per_seed_reads_rows_back_from_csv_text():
    rows = [{"agent": "sumo", "seed": "1", "reason": "timeout", "truck_samples": "0",
             "truck_share_lane1": ""},
            {"agent": "sumo", "seed": "2", "reason": "timeout", "truck_samples": "5",
             "truck_share_lane1": ""}]
    lane1 = per_seed(rows, "sumo", "truck_share_lane1", [1, 2])
    assert math.isnan(lane1[0]) and lane1[1] == 0.0


def _rows(config: str, seeds: range, speed: float) -> list[dict]:
    return [{"config": config, "scenario": "s", "agent": agent, "seed": seed, "episode": 0,
             "reason": "timeout", "avg_speed_mps": speed + seed % 3, "overtakes": 10 + seed % 2,
             "lane_changes_per_km": 0.5, "vehicles_within_100m": 11.0, "truck_samples": 0}
            for agent in ("sumo", "keep_lane") for seed in seeds]


def test_rescore_pools_rows_of_runs_on_other_seeds(tmp_path, capsys):
    from lanesim.experiments.fidelity import get_options, main, write_rows

    for folder, seeds in (("a", range(1000, 1003)), ("b", range(1003, 1006))):
        for config, speed in (("reference", 20.0), ("shipped", 20.0), ("faster", 21.0)):
            write_rows(_rows(config, seeds, speed), tmp_path / folder / f"s-{config}.csv")
    args = ["--scenario", "s", "--seeds", "6", "--rescore", "--out", str(tmp_path / "a"),
            "--rows-from", str(tmp_path / "b"), "--config", "faster={}", "--against", "shipped"]
    assert main(get_options(args)) == 1  # 'faster' is +4.8 % on speed: beyond ±3 %
    out = capsys.readouterr().out
    assert "shipped vs reference, 6 paired seeds (1000..1005)" in out
    assert "faster vs shipped" in out and "informative" in out
    speed_lines = [line for line in out.splitlines() if "mean speed" in line]
    # 3 tables (shipped and faster vs reference, faster vs shipped) × 2 drivers, all 6 seeds
    assert [line.split()[4] for line in speed_lines] == ["6"] * 6
    # speeds 21 → 22 m/s on average: +4.8 %, against the reference and against shipped
    assert sum("×1.048 (+4.8%)" in line for line in speed_lines) == 4
    assert "PASS" not in speed_lines[-1]  # the informative table has no verdict


def test_rows_from_without_rescore_and_an_unknown_against_are_refused(tmp_path, capsys):
    from lanesim.experiments.fidelity import get_options, main

    with pytest.raises(SystemExit) as err:
        get_options(["--rows-from", str(tmp_path)])
    assert err.value.code == 2
    assert main(get_options(["--rescore", "--against", "nothing", "--out", str(tmp_path)])) == 2
    assert "--against nothing: not one of reference, shipped" in capsys.readouterr().out
