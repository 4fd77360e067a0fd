"""Honest frames: augmentation is off by default, seeded, and does what it says."""

from __future__ import annotations

import numpy as np
import pytest

from lanesim.core.errors import LanesimError
from lanesim.observe.augment import Augmentation, preset
from lanesim.observe.lanes.birdseye import BirdsEyeDetector
from lanesim.observe.lanes.score import score_frame
from lanesim.observe.lanes.truth import LaneTruth
from lanesim.observe.render import BirdsEyeRenderer, RenderOptions
from tests.scene import ego_on_lane, road_ego_at

ROAD = (58, 58, 62)


def egos(network, n: int = 4):
    return [ego_on_lane(network, "e1_1", 300.0 + 7.0 * k) for k in range(n)]


def test_off_by_default_and_the_same_frames(highway3):
    assert not Augmentation().enabled and not RenderOptions().augment.enabled
    a, b = BirdsEyeRenderer(highway3), BirdsEyeRenderer(highway3)
    for ego in egos(highway3):
        np.testing.assert_array_equal(a.render(ego), b.render(ego))
    # Bare road between the lines stays exactly the road colour: no noise sneaks in.
    frame = a.render(road_ego_at((1500.0, 0.0), 90.0))
    assert tuple(frame[20, 160]) == ROAD


def test_augmented_frames_are_deterministic_given_a_seed(highway3):
    opts = RenderOptions(augment=preset("all", seed=5))
    renderer = BirdsEyeRenderer(highway3, opts)
    first = [renderer.render(e) for e in egos(highway3)]
    again = BirdsEyeRenderer(highway3, opts)
    for ego, frame in zip(egos(highway3), first, strict=True):
        np.testing.assert_array_equal(again.render(ego), frame)
    other = BirdsEyeRenderer(highway3, RenderOptions(augment=preset("all", seed=6)))
    assert not np.array_equal(other.render(egos(highway3)[0]), first[0])
    again.reseed(5)  # restarts the per-frame sequence
    np.testing.assert_array_equal(again.render(egos(highway3)[0]), first[0])


def test_each_effect_changes_what_it_should(highway3):
    ego = road_ego_at((1500.0, 0.0), 90.0)
    clean = BirdsEyeRenderer(highway3).render(ego).astype(float)

    def render(**kwargs) -> np.ndarray:
        return BirdsEyeRenderer(highway3, RenderOptions(augment=Augmentation(seed=1, **kwargs))
                                ).render(ego).astype(float)

    noisy = render(noise_std=10.0)
    assert np.std(noisy - clean) == pytest.approx(10.0, rel=0.15)
    lit = render(brightness=0.5)
    assert abs(lit.mean() - clean.mean()) > 1.0
    assert np.allclose((lit - lit.mean()).std() / (clean - clean.mean()).std(),
                       np.abs(lit - lit.mean()).mean() / np.abs(clean - clean.mean()).mean(),
                       rtol=0.05)  # a gain and an offset: the picture's shape stays
    shaded = render(shadows=6, shadow_darkness=0.5)
    assert (shaded <= clean + 1e-9).all() and (shaded < clean - 20).any()
    worn = render(worn_markings=0.8)
    paint = clean.min(axis=2) > 200
    assert worn[paint].mean() < clean[paint].mean() - 20  # faded and broken paint
    asphalt = (clean == ROAD).all(axis=2)
    assert np.array_equal(worn[asphalt], clean[asphalt])  # bare asphalt untouched


def test_occluders_park_vehicles_across_the_markings(highway3):
    ego = road_ego_at((1500.0, 0.0), 90.0)
    clean = BirdsEyeRenderer(highway3).render(ego)
    renderer = BirdsEyeRenderer(highway3, RenderOptions(augment=Augmentation(seed=2,
                                                                             occluders=4)))
    hidden = 0
    cols = [round(160 + k * 3.5 / 0.3125) for k in (-1.5, -0.5, 0.5, 1.5)]
    for _ in range(5):
        frame = renderer.render(ego)
        hidden += int((frame[:, cols] != clean[:, cols]).any(axis=2).sum())
    assert hidden > 50


def test_detection_still_works_on_honest_frames(highway3):
    renderer = BirdsEyeRenderer(highway3, RenderOptions(augment=preset("all", seed=3)))
    truth, detector = LaneTruth(highway3), BirdsEyeDetector()
    accuracy = []
    for ego in egos(highway3, 6):
        det = detector.detect(renderer.render(ego))
        accuracy.append(score_frame(det, truth.frame(renderer, ego)).metric.accuracy)
    assert np.mean(accuracy) > 0.9


def test_bad_augmentation_values_are_lanesim_errors():
    with pytest.raises(LanesimError, match="worn_markings"):
        Augmentation(worn_markings=1.5)
    with pytest.raises(LanesimError, match="noise_std"):
        Augmentation(noise_std=-1)
    with pytest.raises(LanesimError, match="unknown preset"):
        preset("fog")
