"""Ground truth from the network, seen through the renderer's own transform."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from lanesim.observe.lanes.truth import LaneTruth, chain_boundaries
from lanesim.observe.lanes.types import ego_lane
from lanesim.observe.render import BirdsEyeRenderer
from tests.scene import ego_on_lane, road_ego_at

MPP = 0.3125


@pytest.mark.sumo
def test_lanes_package_imports_no_sumo():
    # The value types (lanesim.sim.sumo.types, numpy only) are allowed; nothing else of the backend.
    code = ("import sys, lanesim.observe.lanes.birdseye, lanesim.observe.lanes.truth, "
            "lanesim.observe.lanes.score, lanesim.observe.lanes.camera, "
            "lanesim.observe.lanes.overlay, lanesim.observe.lanes.monitor\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('libsumo', 'traci', 'sumolib') or m.startswith('lanesim.sim.sumo') "
            "and m not in ('lanesim.sim.sumo', 'lanesim.sim.sumo.types')]\n"
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_boundaries_chain_across_edges_and_junction_gaps(highway3, lanedrop):
    lines = chain_boundaries(highway3)
    assert len(lines) == 4  # six 1 km edges, four painted lines each: four 6 km lines
    assert all(len(line.edge_ids) == 6 for line in lines)
    assert sorted(bool(line.dashed.any()) for line in lines) == [False, False, True, True]
    # Lane drop 4 → 3: the dashed 2|3 line becomes the narrower road's solid edge,
    # across the junction's 8 m unpainted gap; the 4-lane road's left edge just ends.
    lines = chain_boundaries(lanedrop)
    mixed = [line for line in lines if line.dashed.any() and not line.dashed.all()]
    assert len(mixed) == 1 and len(mixed[0].edge_ids) == 4
    ends = [line for line in lines if line.edge_ids == ("e0", "e1")]
    assert len(ends) == 1 and not ends[0].dashed.any()


def test_frame_truth_on_a_straight_road_has_known_columns(highway3, highway3_renderer):
    truth = LaneTruth(highway3)
    # Middle lane of e1 (y = 0, heading east); left of the heading is north (+y).
    ego = road_ego_at((1500.0, 0.0), 90.0)
    t = truth.frame(highway3_renderer, ego)
    cols = sorted(float(np.nanmean(b.u)) for b in t.boundaries)
    assert cols == pytest.approx([160 - 5.25 / MPP, 160 - 1.75 / MPP,
                                  160 + 1.75 / MPP, 160 + 5.25 / MPP])
    assert all(b.point_count == 40 for b in t.boundaries)
    assert [b.dashed for b in sorted(t.boundaries, key=lambda b: b.u[0])] == \
        [False, True, True, False]
    assert (t.ego_lane_index, t.lane_count) == (1, 3)
    assert t.ego_offset_m == pytest.approx(0.0, abs=1e-9)
    # 0.8 m left of the lane centre: offset +0.8 (SUMO's sign); rightmost lane is 0.
    t = truth.frame(highway3_renderer, road_ego_at((1500.0, 0.8), 90.0))
    assert t.ego_offset_m == pytest.approx(0.8)
    t = truth.frame(highway3_renderer, road_ego_at((1500.0, -3.5), 90.0))
    assert (t.ego_lane_index, t.lane_count) == (0, 3)


def test_truth_agrees_with_the_painted_pixels(highway3, highway3_renderer):
    """The renderer's paint sits where world_to_pixel says, to a tenth of a pixel."""
    truth = LaneTruth(highway3)
    for y in (0.0, 0.13, -0.21):
        for heading in (90.0, 270.0):
            ego = road_ego_at((1500.3, y), heading)
            gray = cv2.cvtColor(highway3_renderer.render(ego), cv2.COLOR_RGB2GRAY).astype(float)
            t = truth.frame(highway3_renderer, ego)
            for b in t.boundaries:
                if not b.dashed:
                    continue  # inner lines: road on both sides
                u = float(np.nanmean(b.u))  # a straight road, heading along it: one column
                c = round(u)
                profile = np.clip(gray[:120, c - 4:c + 5] - 58.0, 0, None)
                profile = profile[profile.max(axis=1) > 150]  # rows with a dash
                assert len(profile) > 10
                centroid = (profile * np.arange(c - 4, c + 5)).sum() / profile.sum()
                assert centroid == pytest.approx(u, abs=0.1)


def test_ego_lane_rule_counts_dashed_lines_to_the_first_solid_one():
    # (column, dashed, angle): an on-ramp's solid edge beyond the road's solid edge.
    crossings = [(130.0, False, 0.0), (141.2, True, 0.0), (152.4, True, 0.0),
                 (163.6, False, 0.0), (166.0, False, 0.0), (177.2, False, 0.0)]
    lane = ego_lane(crossings, 147.0, MPP)
    assert (lane.index, lane.lane_count) == (1, 3)
    assert lane.offset_m == pytest.approx((146.8 - 147.0) * MPP)
    assert ego_lane(crossings[:2], 160.0, MPP).index is None  # nothing on the right


def test_curved_road_truth_follows_the_curve(curved):
    renderer = BirdsEyeRenderer(curved)
    ego = ego_on_lane(curved, "e1_1", 130.0)  # mid-curve, 400 m radius
    t = LaneTruth(curved).frame(renderer, ego)
    assert len(t.boundaries) == 5 and (t.ego_lane_index, t.lane_count) == (1, 4)
    for b in t.boundaries:
        sag = b.u[20] - (b.u[0] + b.u[-1]) / 2  # a 400 m arc over ±50 m: ~3 m = ~10 px
        assert abs(sag) > 5
