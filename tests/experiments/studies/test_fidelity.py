"""The fidelity guard (lanesim.experiments.fidelity): its statistics and pairing on
hand-computed numbers, the traffic probe on hand-made snapshots, and one short real run
with a candidate of spread egos."""

from __future__ import annotations

import csv
import math
from collections import Counter

import numpy as np
import pytest

from lanesim.experiments.fidelity.compare import (
    clusters,
    compare,
    group_seeds,
    pair_seed,
    paired,
    per_seed,
    table,
)
from lanesim.experiments.fidelity.episodes import (
    ProbingIdle,
    lane_shares,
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


def test_probe_counts_near_vehicles_and_pools_truck_lanes():
    snapshots = {0: _snapshot(2.0)}  # ego centre (0, 0): a at 44 m, b at 102.05 m, c, d at 114 m
    probe = ProbingIdle("sumo", lambda: snapshots)
    assert probe.act(None, {"time_s": 0.0}) == 1
    snapshots[0] = _snapshot(20.0)  # ego centre (0, 18): a, b (at 120 m: no), c, d (96 m)
    probe.act(None, {"time_s": 0.5})
    row = probe.measures()
    assert row["vehicles_within_100m"] == pytest.approx((2 + 3) / 2)
    # trucks near: a (lane 1) twice, d (lane 1) once
    assert row["truck_samples"] == 3 and row["truck_share_lane1"] == 1.0
    assert row["truck_share_lane0"] == 0.0 and "truck_share_lane2" not in row


def test_probe_samples_each_ego_of_a_group_once_per_decision_from_its_own_snapshot():
    # The group loop asks once per live ego per decision, all with the decision's time.
    snapshots = {0: _snapshot(2.0), 1: _snapshot(20.0)}
    probe = ProbingIdle("keep_lane", lambda: snapshots)
    for _ in snapshots:  # decision 1: both egos
        probe.act(None, {"time_s": 0.0})
    del snapshots[1]  # ego 1's episode ended: decision 2 samples ego 0 only
    probe.act(None, {"time_s": 0.5})
    ego0, ego1 = probe.measures(0), probe.measures(1)
    assert ego0["vehicles_within_100m"] == 2 and ego0["truck_samples"] == 2  # a twice
    assert ego1["vehicles_within_100m"] == 3 and ego1["truck_samples"] == 2  # a and d once
    assert math.isnan(probe.measures(2)["vehicles_within_100m"])  # an ego never seen
    probe.reset()
    assert math.isnan(probe.measures(0)["vehicles_within_100m"])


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


# -- K spread egos: pairing, clusters, rows -------------------------------------------


def _as_group(rows: list[dict], egos: int, first: int = 1000) -> list[dict]:
    """Rows on seeds ``first …`` re-keyed as the egos of groups on every ``egos``-th seed."""
    out = []
    for row in rows:
        group = row["seed"] - (row["seed"] - first) % egos
        out.append({**row, "seed": group, "ego": row["seed"] - group})
    return out


def test_pair_seed_adds_the_ego_index_and_groups_run_on_every_kth_seed():
    assert pair_seed({"seed": 1004, "ego": 2}) == 1006
    assert pair_seed({"seed": "1004", "ego": ""}) == 1004  # read back from a CSV
    assert pair_seed({"seed": 1004}) == 1004  # rows written before the ego column
    assert group_seeds(range(1000, 1008), 4) == [1000, 1004]
    assert group_seeds(range(1000, 1003), 1) == [1000, 1001, 1002]


def test_clusters_join_the_seeds_whose_egos_shared_a_group_episode():
    seeds = list(range(1000, 1008))
    single = _rows("reference", range(1000, 1008), 20.0)
    assert clusters(seeds, single, single) == seeds  # one ego: every pair on its own
    fours = _as_group(single, 4)
    assert clusters(seeds, single, fours) == [1000] * 4 + [1004] * 4
    assert clusters(seeds, _as_group(single, 2), fours) == [1000] * 4 + [1004] * 4
    # groups of 2 against groups of 3 overlap on 6 seeds: one cluster
    six = _rows("x", range(1000, 1006), 20.0)
    assert len(set(clusters(seeds[:6], _as_group(six, 2), _as_group(six, 3)))) == 1


def test_paired_with_clusters_averages_each_cluster_before_the_interval():
    # differences 1, 3 (cluster a) and 2, 6 (cluster b): mean 3; cluster means 2 and 4,
    # so the interval is the t-interval of two values: 3 ± t(0.975, 1) · √2 / √2
    p = paired([0.0] * 4, [1.0, 3.0, 2.0, 6.0], relative=False, cluster_of=[7, 7, 9, 9])
    assert (p.n, p.clusters, p.estimate) == (4, 2, pytest.approx(3.0))
    assert (p.ci_low, p.ci_high) == pytest.approx((3 - 12.7062047, 3 + 12.7062047))
    means = paired([0.0, 0.0], [2.0, 4.0], relative=False)
    assert (means.ci_low, means.ci_high) == pytest.approx((p.ci_low, p.ci_high))
    # every pair its own cluster: the ordinary paired t-interval (test above)
    assert paired([10, 20, 30], [11, 22, 33], relative=True).clusters == 3


def test_compare_pairs_each_ego_with_the_reference_on_its_group_seed_plus_ego():
    seeds = list(range(1000, 1008))
    reference = _rows("reference", range(1000, 1008), 20.0)
    # each ego drives exactly 1 m/s faster than its reference episode: the speed varies
    # with the seed (seed % 3), so pairing by the group's seed alone would not see +1
    candidate = _as_group(_rows("egos4", range(1000, 1008), 21.0), 4)
    checks = {(agent, crit.column): p for agent, crit, p in compare(reference, candidate, seeds)}
    speed = checks[("sumo", "avg_speed_mps")]
    assert (speed.n, speed.clusters) == (8, 2)
    assert speed.candidate_mean - speed.reference_mean == pytest.approx(1.0)
    assert speed.ci_low == pytest.approx(speed.estimate) == pytest.approx(speed.ci_high)
    assert checks[("keep_lane", "overtakes")].estimate == 0.0
    text, ok = table(compare(reference, candidate, seeds))
    assert not ok and "8 (2 groups)" in text  # +1 m/s on ~21 m/s is beyond ±3 %


def test_rescore_of_a_group_candidate_names_its_pairs(tmp_path, capsys):
    from lanesim.experiments.fidelity import get_options, main, write_rows

    for config, speed in (("reference", 20.0), ("shipped", 20.0), ("egos4", 20.2)):
        rows = _rows(config, range(1000, 1008), speed)
        write_rows(_as_group(rows, 4) if config == "egos4" else rows,
                   tmp_path / f"s-{config}.csv")
    args = ["--scenario", "s", "--seeds", "8", "--rescore", "--out", str(tmp_path),
            "--config", "egos4={}", "--against", "shipped"]
    assert main(get_options(args)) == 0  # +1 % speed: inside ±3 %
    out = capsys.readouterr().out
    assert ("egos4 vs reference, 8 paired ego-episodes (1000..1007): 2 episodes of 4 "
            "spread egos (seeds 1000, 1004), ego k paired with seed + k") in out
    assert "egos4 vs shipped" in out
    # both tables, every row: sumo's 4 criteria, keep_lane's 3 (no trucks, no shares)
    assert out.count("8 (2 groups)") == 2 * (4 + 3)
    with (tmp_path / "s-egos4.csv").open(newline="") as f:  # sorted by agent, seed, ego
        keys = [(r["agent"], r["seed"], r["ego"]) for r in csv.DictReader(f)]
    assert keys[:5] == [("keep_lane", "1000", "0"), ("keep_lane", "1000", "1"),
                        ("keep_lane", "1000", "2"), ("keep_lane", "1000", "3"),
                        ("keep_lane", "1004", "0")]


@pytest.mark.parametrize(("egos", "seeds", "message"), [
    ('{"count":3,"placement":"spread"}', "8", "--seeds 8 is not a multiple of its 3 egos"),
    ('{"count":2,"placement":"together"}', "8", "the guard compares spread egos"),
])
def test_a_group_candidate_the_guard_cannot_pair_is_refused(tmp_path, capsys, egos, seeds,
                                                             message):
    from lanesim.experiments.fidelity import get_options, main

    args = ["--seeds", seeds, "--out", str(tmp_path), "--config", f'g={{"egos":{egos}}}']
    assert main(get_options(args)) == 2  # before anything runs
    assert message in capsys.readouterr().out
    assert not list(tmp_path.iterdir())


@pytest.mark.sumo
def test_two_spread_egos_pair_with_the_reference_on_seed_plus_ego(tmp_path, capsys):
    from lanesim.experiments.fidelity import get_options, main

    args = ["--seeds", "2", "--duration", "10", "--workers", "1", "--out", str(tmp_path),
            "--config", 'egos2={"egos":{"count":2,"placement":"spread"}}']
    assert main(get_options(args)) in (0, 1)  # 10 s episodes: the verdict means nothing
    out = capsys.readouterr().out
    assert "egos2 vs reference, 2 paired ego-episodes (1000..1001): 1 episode of 2" in out

    def rows(config: str) -> list[dict]:
        with (tmp_path / f"highway3_dense-{config}.csv").open(newline="") as f:
            return list(csv.DictReader(f))

    group, reference = rows("egos2"), rows("reference")
    assert sorted((r["agent"], r["seed"], r["ego"]) for r in group) == [
        (agent, "1000", ego) for agent in ("keep_lane", "sumo") for ego in "01"]
    assert all(r["reason"] != "error" and r["egos"] == "2" for r in group)
    assert {r["sumo_seed"] for r in group} == {"1000000"}  # one simulation, seed 1000
    assert {(r["step_length_s"], r["window"]) for r in group} == {
        ("0.5", "300 m behind, 600 m ahead of each ego, upkeep every 4 s")}
    assert all(math.isfinite(float(r["vehicles_within_100m"])) for r in group)
    assert len({r["distance_m"] for r in group if r["agent"] == "sumo"}) == 2  # two egos
    # ego 1 pairs with the reference episode on seed 1001, a simulation of its own
    assert {pair_seed(r) for r in group} == {pair_seed(r) for r in reference} == {1000, 1001}
    assert {r["seed"]: r["sumo_seed"] for r in reference} == {"1000": "1000000",
                                                             "1001": "1001000"}
    assert all(r["egos"] == "1" and r["step_length_s"] == "0.1" for r in reference)
