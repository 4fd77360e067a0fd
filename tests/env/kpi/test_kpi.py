"""KPI tracker on hand-made snapshots with known answers (no SUMO stepping)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanesim.env.kpi import KpiTracker
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import Collision, EgoState, Neighbours, Snapshot


def ego(t_pos: float, lane: int = 1, road: str = "e", speed: float = 20.0,
        odometer: float | None = None, offset: float = 0.0, leader=None,
        gap: float = math.inf) -> EgoState:
    return EgoState(x_m=t_pos, y_m=0.0, angle_deg=90.0, speed_mps=speed, length_m=5.0,
                    width_m=1.8, lane_index=lane, lane_id=f"{road}_{lane}", road_id=road,
                    lane_pos_m=t_pos, lateral_offset_m=offset,
                    odometer_m=t_pos if odometer is None else odometer,
                    leader_id=leader, leader_gap_m=gap)


def others(*vehicles) -> Neighbours:
    """vehicles: (id, lane_pos_m, speed, road)."""
    if not vehicles:
        return Neighbours.empty()
    n = len(vehicles)
    return Neighbours(
        ids=tuple(v[0] for v in vehicles),
        front_xy_m=np.array([[v[1], 3.2] for v in vehicles]),
        angle_deg=np.full(n, 90.0), speed_mps=np.array([v[2] for v in vehicles]),
        length_m=np.full(n, 5.0), width_m=np.full(n, 1.8), lane_index=np.zeros(n, int),
        lane_pos_m=np.array([v[1] for v in vehicles]),
        road_ids=tuple(v[3] if len(v) > 3 else "e" for v in vehicles),
        type_ids=("car",) * n)


@pytest.fixture(scope="module")
def straight(straight_net) -> RoadNetwork:
    return RoadNetwork(straight_net)


def test_overtaking_one_slower_vehicle_counts_once(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(100.0), others(("slow", 140.0, 10.0))))
    # The ego at 20 m/s passes a car at 10 m/s; both side by side for a while.
    for k in range(1, 21):
        t = k * 0.5
        e, s = 100.0 + 20 * t, 140.0 + 10 * t
        kpi.update(Snapshot(t, ego(e), others(("slow", s, 10.0))))
    row = kpi.row()
    assert row["overtakes"] == 1
    assert row["overtaken_by"] == 0


def test_side_by_side_jitter_is_not_an_overtake(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(100.0), others(("v", 130.0, 20.0))))
    for k, gap in enumerate([2.0, -2.0, 3.0, -1.0, 1.0, 2.0, 20.0], start=1):
        kpi.update(Snapshot(k * 0.5, ego(100.0 + k), others(("v", 100.0 + k + gap, 20.0))))
    assert kpi.row()["overtakes"] == 0 and kpi.row()["overtaken_by"] == 0


def test_being_overtaken_counts_in_overtaken_by(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(200.0), others(("fast", 170.0, 30.0))))
    for k in range(1, 21):
        t = k * 0.5
        kpi.update(Snapshot(t, ego(200.0 + 15 * t), others(("fast", 170.0 + 30 * t, 30.0))))
    row = kpi.row()
    assert (row["overtakes"], row["overtaken_by"]) == (0, 1)


def test_vehicles_off_the_route_have_no_side(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(100.0), others(("ramp", 140.0, 5.0, "ramp_edge"))))
    kpi.update(Snapshot(5.0, ego(200.0), others(("ramp", 150.0, 5.0, "ramp_edge"))))
    assert kpi.row()["overtakes"] == 0


def test_average_speed_is_time_weighted(straight):
    # 10 s at 10 m/s then 30 s at 30 m/s: 1000 m in 40 s = 25 m/s (the mean of the
    # two speeds, 20 m/s, would be wrong).
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(0.0, speed=10.0), Neighbours.empty()))
    kpi.update(Snapshot(10.0, ego(100.0, speed=10.0), Neighbours.empty()))
    kpi.update(Snapshot(40.0, ego(1000.0, speed=30.0), Neighbours.empty()))
    row = kpi.row()
    assert row["avg_speed_mps"] == pytest.approx(25.0)
    assert row["avg_speed_kmh"] == pytest.approx(90.0)
    assert row["distance_m"] == pytest.approx(1000.0)


def test_a_lane_change_counts_one(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(100.0, lane=1), Neighbours.empty()))
    kpi.update(Snapshot(0.5, ego(110.0, lane=1, offset=0.6), Neighbours.empty()))
    kpi.update(Snapshot(1.0, ego(120.0, lane=2, offset=-1.0), Neighbours.empty()))
    kpi.update(Snapshot(1.5, ego(130.0, lane=2, offset=0.0), Neighbours.empty()))
    assert kpi.row()["lane_changes"] == 1
    assert kpi.row()["lane_changes_per_km"] == pytest.approx(1 / 0.03)


def test_lane_index_change_from_road_geometry_counts_zero(lane_drop_net):
    net = RoadNetwork(lane_drop_net)
    # A lane of 'a' whose connection leads to a lane of 'b' with another index.
    shifted = [(f, t) for f, ts in net.lane_successors.items() for t in ts
               if f.startswith("a_") and t.startswith("b_") and f[-1] != t[-1]]
    assert shifted, "netconvert should shift lane indices at a 4→3 drop"
    (frm, to) = shifted[0]
    kpi = KpiTracker(net, ("a", "b"))
    kpi.start(Snapshot(0.0, ego(990.0, lane=int(frm[-1]), road="a"), Neighbours.empty()))
    kpi.update(Snapshot(0.5, ego(0.0, lane=int(to[-1]), road=":n1_0", odometer=1000.0),
                        Neighbours.empty()))
    kpi.update(Snapshot(1.0, ego(10.0, lane=int(to[-1]), road="b", odometer=1010.0),
                        Neighbours.empty()))
    assert kpi.row()["lane_changes"] == 0
    # Whereas arriving on a lane the old one does not lead to is a lane change.
    others_b = [lane for lane in ("b_0", "b_1", "b_2") if lane not in net.lane_successors[frm]]
    kpi2 = KpiTracker(net, ("a", "b"))
    kpi2.start(Snapshot(0.0, ego(990.0, lane=int(frm[-1]), road="a"), Neighbours.empty()))
    kpi2.update(Snapshot(1.0, ego(10.0, lane=int(others_b[0][-1]), road="b",
                                  odometer=1010.0), Neighbours.empty()))
    assert kpi2.row()["lane_changes"] == 1


def test_collisions_count_distinct_events(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(100.0), Neighbours.empty()))
    hit = [Collision("v1", "collision", True)]
    kpi.update(Snapshot(0.5, ego(110.0), Neighbours.empty(), collisions=hit))
    kpi.update(Snapshot(1.0, ego(111.0), Neighbours.empty(), collisions=hit))
    assert kpi.row()["collisions"] == 1


def test_min_ttc_to_the_leader(straight):
    kpi = KpiTracker(straight, ("e",))
    kpi.start(Snapshot(0.0, ego(100.0), Neighbours.empty()))
    assert math.isnan(kpi.row()["min_ttc_s"])  # never closed in on anyone
    # Closing at 20 − 10 = 10 m/s with 30 m, then 20 m of gap: TTC 3 s, then 2 s.
    kpi.update(Snapshot(0.5, ego(100.0, leader="lead", gap=30.0),
                        others(("lead", 135.0, 10.0))))
    kpi.update(Snapshot(1.0, ego(110.0, leader="lead", gap=20.0),
                        others(("lead", 135.0, 10.0))))
    assert kpi.row()["min_ttc_s"] == pytest.approx(2.0)
