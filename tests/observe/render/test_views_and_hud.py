"""road_up vs heading_up views, and the HUD on frames meant for people."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lanesim.core.errors import LanesimError
from lanesim.env import LanesimEnv
from lanesim.env.actions import Action
from lanesim.observe.hud import HudState, draw_hud
from lanesim.observe.render import BirdsEyeRenderer, RenderOptions
from lanesim.sim.network import RoadNetwork
from tests.scene import ego_at

HALF = RenderOptions().size_px / 2
MPP = RenderOptions().metres_per_pixel


@pytest.fixture(scope="module")
def straight(straight_net) -> RoadNetwork:
    return RoadNetwork(straight_net)  # edge 'e' heading east


def ego_on_middle_lane(network: RoadNetwork, angle_deg: float):
    lane_y = network.edges["e"].lanes[1].shape[0, 1]
    return ego_at((1000.0, lane_y), angle_deg)


def changed_box(a: np.ndarray, b: np.ndarray):
    rows, cols = np.nonzero(np.any(a != b, axis=2))
    return (rows.min(), rows.max(), cols.min(), cols.max()) if len(rows) else None


def test_road_up_keeps_the_scene_still_and_turns_only_the_ego(straight):
    renderer = BirdsEyeRenderer(straight)
    straight_ego = ego_on_middle_lane(straight, 90.0)
    turned_ego = ego_on_middle_lane(straight, 105.0)  # mid lane change: 15° to the right
    upright = renderer.render(straight_ego)
    road_up = renderer.render(turned_ego, view_heading_deg=90.0)
    heading_up = renderer.render(turned_ego)
    # road_up: only the ego's box differs, near the centre.
    r0, r1, c0, c1 = changed_box(upright, road_up)
    reach = 3.5 / MPP  # the turned box reaches 2.65 m, plus anti-aliasing
    assert HALF - reach <= r0 and r1 <= HALF + reach and HALF - reach <= c0 and c1 <= HALF + reach
    # heading_up: the whole scene tilts, so the markings differ far from the ego.
    r0, r1, _, _ = changed_box(upright, heading_up)
    assert r0 < 20 and r1 > 300
    # The ego's box is turned: its front-right corner region is painted in road_up only.
    front_right = (round(HALF - 1.8 / MPP), round(HALF + 1.2 / MPP))  # 1.8 m ahead, 1.2 right
    assert road_up[front_right][0] > 180 and road_up[front_right][1] < 90  # ego red
    assert upright[front_right][0] < 100  # asphalt: the upright box is 0.9 m wide
    # The transforms follow the view: 10 m along the road is straight up the frame.
    ahead = np.array([[turned_ego.centre_m[0] + 10.0, turned_ego.centre_m[1]]])
    np.testing.assert_allclose(renderer.world_to_pixel(ahead, turned_ego, 90.0),
                               [[HALF, HALF - 10.0 / MPP]], atol=1e-9)
    np.testing.assert_allclose(
        renderer.pixel_to_world(renderer.world_to_pixel(ahead, turned_ego, 90.0), turned_ego,
                                90.0), ahead, atol=1e-9)


def test_hud_sits_beside_the_road_and_shows_its_lines():
    frame = np.full((320, 320, 3), 100, np.uint8)
    hud = HudState(speed_mps=25.0, target_speed_mps=30.0, lane_index=0, lane_count=3,
                   action="FASTER", step=12, time_s=6.0, reward=0.81, episode_return=9.3)
    assert hud.lines() == ["90 km/h set 108", "lane 1/3 from R", "act FASTER",
                           "#12  6.0 s", "r +0.81 sum +9.3"]
    # The road occupies columns 100-150: more room on the right, so the panel goes there.
    out = draw_hud(frame, hud, (100.0, 150.0))
    r0, r1, c0, c1 = changed_box(frame, out)
    assert c0 > 150 and r0 < 10 and r1 < 120
    assert (out[r0:r1, c0:c1] > 200).any()  # white text on the darkened panel
    left = draw_hud(frame, hud, (200.0, 250.0))
    assert changed_box(frame, left)[3] < 200


@pytest.mark.sumo
def test_render_has_the_hud_and_road_up_by_default_and_options_turn_them_off():
    short = {"episode": {"duration_s": 10.0}, "traffic": {"warmup_s": 30.0}}
    plain = RenderOptions(view="heading_up", hud=False)
    with (LanesimEnv("highway3/light", render_mode="rgb_array", overrides=short) as env,
          LanesimEnv("highway3/light", render_mode="rgb_array", overrides=short,
                     render_options=plain) as off):
        for e in (env, off):
            e.reset(seed=2)
            e.step(Action.FASTER)
        assert env.renderer.options.view == "road_up" and env.renderer.options.hud
        np.testing.assert_array_equal(off.render(), off.frame())  # neither HUD nor road_up
        framed = env.render()
        r0, r1, c0, c1 = changed_box(env.frame(), framed)
        assert r0 < 10 and r1 < 120  # the HUD panel at the top; the road below unchanged
        assert abs(env.snapshot.time_s - off.snapshot.time_s) < 1e-9
    with pytest.raises(LanesimError, match="view"):
        dataclasses.replace(RenderOptions(), view="north_up")
