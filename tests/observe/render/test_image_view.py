"""The observation image's own extent (``image_across_m`` × ``image_along_m``, the ego
``image_ahead_fraction`` of the way up): known pixels for hand-placed vehicles, the
default unchanged to the byte, and bad values refused in one line."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from lanesim.core.bundled import bundled_net_path
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import load_scenario
from lanesim.observe.render import BirdsEyeRenderer, RenderOptions, gray, observation_renderer
from lanesim.sim.network import RoadNetwork
from tests.scene import ego_at, ego_on_lane, egos_in_traffic, relative, vehicles

OPT = RenderOptions()
SIZE = 80
ACROSS_M, ALONG_M, AHEAD = 30.0, 120.0, 0.75  # 0.375 m/px across, 1.5 m/px along
LANE_W = 3.2


def expected_pixel(ahead_m: float, left_m: float) -> tuple[int, int]:
    """(row, col) of a point in the ego frame, from the documented convention alone."""
    return (round(SIZE * AHEAD - ahead_m / (ALONG_M / SIZE)),
            round(SIZE / 2 - left_m / (ACROSS_M / SIZE)))


@pytest.fixture(scope="module")
def straight(straight_net) -> RoadNetwork:
    return RoadNetwork(straight_net)  # edge 'e' heading east, 3 lanes 3.2 m wide


@pytest.fixture(scope="module")
def narrow(straight):
    return observation_renderer(straight, OPT, SIZE, ACROSS_M, ALONG_M, AHEAD)


def middle_lane_ego(network: RoadNetwork, x_m: float = 1000.0):
    return ego_at((x_m, network.edges["e"].lanes[1].shape[0, 1]), 90.0)


def test_vehicles_land_on_their_pixels(narrow, straight):
    ego = middle_lane_ego(straight)
    ahead = relative(ego, 20.0, LANE_W)  # the left lane, 20 m ahead
    far = relative(ego, 80.0, -LANE_W)  # beyond the default view's 50 m, within 90 m
    behind = relative(ego, -20.0, -LANE_W)
    frame = narrow.render(ego, vehicles((ahead, 90.0, 4.5, 1.8, "car"),
                                        (far, 90.0, 12.0, 2.5, "truck"),
                                        (behind, 90.0, 4.5, 1.8, "car")))
    assert frame.shape == (SIZE, SIZE, 3)
    row, col = expected_pixel(20.0, LANE_W)
    assert (row, col) == (47, 31)  # 13.3 px up (1.5 m/px), 8.5 px left (0.375 m/px)
    assert tuple(frame[row, col]) == OPT.car_rgb
    row, col = expected_pixel(80.0, -LANE_W)
    assert (row, col) == (7, 49)
    assert tuple(frame[row, col]) == OPT.type_rgb["truck"]
    row, col = expected_pixel(-20.0, -LANE_W)
    assert tuple(frame[row, col]) == OPT.car_rgb
    assert narrow.ego_pixel == (40.0, 60.0)
    assert tuple(frame[60, 40]) == OPT.ego_rgb
    # A 4.5 m × 1.8 m car is 3 px tall (rows 45.2-48.2) and 4.8 px wide (29.1-33.9).
    rows = np.flatnonzero((frame[:55, 31] == OPT.car_rgb).all(axis=1))
    cols = np.flatnonzero((frame[47] == OPT.car_rgb).all(axis=1))
    assert {46, 47, 48} <= set(rows) <= set(range(45, 50))
    assert {30, 31, 32, 33} <= set(cols) <= set(range(29, 35))
    np.testing.assert_allclose(narrow.world_to_pixel(np.array([ahead]), ego),
                               [[40 - LANE_W / 0.375, 60 - 20.0 / 1.5]], atol=1e-9)


def test_road_spans_its_true_width(narrow, straight):
    ego = middle_lane_ego(straight)
    frame = narrow.render(ego)
    top = frame[:45]  # clear of the ego
    # Lane centres (±3.2 m, 8.5 px from the ego's column) are bare road all the way up;
    # the road's edges at ±4.8 m (12.8 px) lie within ~1.7 px of paint; then ground.
    for col in (round(40 - LANE_W / 0.375), 40, round(40 + LANE_W / 0.375)):
        assert (top[:, col] == OPT.road_rgb).all(), col
    for col in (round(40 - 4.8 / 0.375) - 3, round(40 + 4.8 / 0.375) + 3):
        assert (top[:, col] == OPT.background_rgb).all(), col
    # The 9.6 m road (and its edge paint) covers ~27 columns here, ~9 in the default
    # view's 100 m (plus a column of blur each side).
    default = observation_renderer(straight, OPT, SIZE).render(ego)
    def road_columns(img):  # columns not bare ground
        return (img[:30] != OPT.background_rgb).any(axis=(0, 2)).sum()
    assert road_columns(frame) >= 27 and road_columns(default) <= 11


@pytest.mark.parametrize("angle_deg", [0.0, 33.0, 211.5])
def test_heading_up_with_anisotropic_pixels(straight, angle_deg):
    renderer = observation_renderer(straight, OPT, SIZE, ACROSS_M, ALONG_M, AHEAD)
    ego = ego_at((1000.0, 300.0), angle_deg)  # off the road: only vehicles on ground
    ahead, right = relative(ego, 30.0, 0.0), relative(ego, 0.0, -9.0)
    frame = renderer.render(ego, vehicles((ahead, angle_deg, 4.5, 1.8, "car"),
                                          (right, angle_deg + 90, 4.5, 1.8, "car")))
    assert tuple(frame[expected_pixel(30.0, 0.0)]) == OPT.car_rgb
    # Turned 90°: its 4.5 m length runs across (12 px), its 1.8 m width along (1.2 px).
    row, col = expected_pixel(0.0, -9.0)
    assert (frame[row, col - 5:col + 6] == OPT.car_rgb).all()
    assert tuple(frame[row - 3, col]) == OPT.background_rgb  # 2 px beyond its edge
    pts = np.random.default_rng(2).uniform(-40, 40, (30, 2)) + ego.centre_m
    np.testing.assert_allclose(renderer.pixel_to_world(renderer.world_to_pixel(pts, ego), ego),
                               pts, atol=1e-9)


#: Default observation images of the scenes below, hashed with the code before the
#: image extent became configurable (OpenCV and numpy as pinned). A deliberate change
#: to how the default image is drawn changes it: then say so in the commit.
DEFAULT_IMAGES_SHA256 = "664e2e2251217f5943abaeb6bc0d79524c4909b813f8a96d6f067d7e99425fba"


def test_default_image_is_unchanged_to_the_byte():
    digest = hashlib.sha256()
    for road in ("highway3", "highway4_curved", "onramp", "lanedrop"):
        network = RoadNetwork(bundled_net_path(road))
        defaults = (observation_renderer(network, OPT, SIZE),
                    observation_renderer(network, OPT, SIZE, 100.0, 100.0, 0.5))
        lane = next(ln for e in network.edges.values() for ln in e.lanes if ln.index == 1)
        for s_m in (30.0, 200.0, 417.3, 800.0):
            ego = ego_on_lane(network, lane.id, s_m, 0.4)
            scene = vehicles(
                (relative(ego, 20.0, 3.2), ego.angle_deg + 3, 4.5, 1.8, "car"),
                (relative(ego, -31.0, -3.2), ego.angle_deg - 2, 12.0, 2.5, "truck"),
                (relative(ego, 7.3, 0.2), ego.angle_deg + 60, 4.0, 1.8, "car"))
            image, explicit = (gray(r.render(ego, scene)) for r in defaults)
            assert image.tobytes() == explicit.tobytes()  # 100 m is the full frame's
            digest.update(image.tobytes())
    assert digest.hexdigest() == DEFAULT_IMAGES_SHA256


@pytest.mark.parametrize(("values", "message"), [
    ({"image_across_m": 5.0}, "observation.image_across_m = 5.0 is out of range "
     "(give 0 (the full frame's extent) or 10 to 1000 m)"),
    ({"image_along_m": -30.0}, "image_along_m = -30.0 is out of range"),
    ({"image_along_m": 2000.0}, "image_along_m = 2000.0 is out of range"),
    ({"image_ahead_fraction": 1.2}, "image_ahead_fraction = 1.2 is out of range"),
    ({"image_ahead_fraction": float("nan")}, "is not a finite number"),
    ({"image_across_m": 10.0, "image_along_m": 400.0}, "10 m × 400 m at image_size_px = 80 "
     "is too elongated (its road is drawn at the finer axis' scale, where the longer side "
     "would be 3200 px"),
])
def test_bad_extents_are_refused(values, message):
    with pytest.raises(LanesimError) as err:
        load_scenario("highway3/dense", {"observation": values})
    assert message in str(err.value) and "\n" not in str(err.value)


def test_bad_extent_from_the_cli_is_one_line_and_exit_2(run_cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[network]\nname = "highway3"\n[observation]\nimage_across_m = 4\n')
    result = run_cli("scenario", "show", bad)
    assert result.status == 2
    assert result.error_line() == (f"lanesim: error: {bad.resolve()}: observation."
                                   "image_across_m = 4.0 is out of range (give 0 (the full "
                                   "frame's extent) or 10 to 1000 m)")


def test_keys_are_listed_and_reach_covers_the_image(run_cli):
    lines = run_cli("scenario", "keys").out.splitlines()
    for key in ("image_across_m", "image_along_m", "image_ahead_fraction"):
        assert any(line.startswith(f"observation.{key} ") for line in lines), key
    default = load_scenario("highway3/dense").observation
    assert default.image_ground_m == (100.0, 100.0) and default.reach_m == 100.0
    long = load_scenario("highway3/dense", {"observation": {
        "image_across_m": 30.0, "image_along_m": 200.0, "image_ahead_fraction": 0.75}})
    assert long.observation.reach_m == pytest.approx(np.hypot(15.0, 150.0))


def test_many_egos_frames_placed_at_once_equal_one_by_one(straight):
    """prefetch() (one SUMO, many egos): the frames of render(), byte for byte, for the
    observation image and the full frame, egos with vehicles around, with none and with
    vehicles partly outside the frame; a road_up view ignores the placement."""
    lane_y = straight.edges["e"].lanes[1].shape[0, 1]
    pairs = egos_in_traffic(lane_y, np.random.default_rng(3), per_ego=3, reach_m=90.0,
                            left_m=9.0, length_m=4.5, width_m=1.8, types=("car", "truck"))
    for make in (lambda: observation_renderer(straight, OPT, SIZE, ACROSS_M, ALONG_M, AHEAD),
                 lambda: BirdsEyeRenderer(straight, OPT)):
        one_by_one, at_once = make(), make()
        expected = [one_by_one.render(ego, nb) for ego, nb in pairs]
        at_once.prefetch(pairs)
        got = [at_once.render(ego, nb) for ego, nb in pairs]
        assert not at_once._placed  # each placement drawn once
        for e, g in zip(expected, got, strict=True):
            assert np.array_equal(e, g)
        assert any(e.std() > 0 for e in expected)
        at_once.prefetch(pairs)
        ego, nb = pairs[-1]
        assert np.array_equal(at_once.render(ego, nb, view_heading_deg=90.0),
                              one_by_one.render(ego, nb, view_heading_deg=90.0))
