"""Reward terms on hand-made decisions, and the headway term fed by real SUMO."""

from __future__ import annotations

import math

import pytest

from lanesim.core.config import build
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import RewardConfig
from lanesim.env import LanesimEnv
from lanesim.env.actions import Action
from lanesim.env.rewards import DecisionOutcome, reward_terms


def outcome(**changes) -> DecisionOutcome:
    base = dict(speed_mps=20.0, max_speed_mps=40.0, collided=False,
                lane_change_started=False, lane_centre_distance_m=0.0,
                request_refused=False, leader_gap_m=math.inf)
    return DecisionOutcome(**{**base, **changes})


HEADWAY = RewardConfig(headway_weight=-1.0, headway_s=2.0)


@pytest.mark.parametrize(("gap_m", "speed_mps", "expected"), [
    (40.0, 20.0, 0.0),     # 2 s: exactly at the threshold, no cost
    (60.0, 20.0, 0.0),     # 3 s: beyond it
    (20.0, 20.0, -0.5),    # 1 s of 2 s: half the weight
    (10.0, 20.0, -0.75),   # 0.5 s
    (0.0, 20.0, -1.0),     # touching: the whole weight
    (-1.0, 20.0, -1.0),    # overlapping (SUMO's gap can go negative): clipped
    (math.inf, 20.0, 0.0),  # no leader within range
    (1.0, 1.9, 0.0),       # nearly stopped: off, as the lane-centre term
])
def test_headway_term_by_hand(gap_m, speed_mps, expected):
    terms = reward_terms(HEADWAY, outcome(leader_gap_m=gap_m, speed_mps=speed_mps))
    assert terms["headway"] == pytest.approx(expected)
    # the other terms do not see the leader
    assert terms["speed"] == pytest.approx(speed_mps / 40.0)


def test_headway_term_is_off_by_default():
    assert reward_terms(RewardConfig(), outcome(leader_gap_m=1.0))["headway"] == 0.0


def test_collision_and_lane_change_terms_by_hand():
    terms = reward_terms(RewardConfig(), outcome(collided=True, lane_change_started=True,
                                                 lane_centre_distance_m=1.0))
    assert terms["collision"] == -10.0
    assert terms["lane_change"] == -0.05
    assert terms["lane_centre"] == pytest.approx(0.1 * math.exp(-1.2))


@pytest.mark.parametrize(("key", "value"), [("headway_weight", 0.5), ("headway_s", 0.0)])
def test_bad_headway_settings_are_refused(key, value):
    with pytest.raises(LanesimError, match=f"reward.{key}|{key}"):
        build(RewardConfig, {key: value}, "s.toml::reward")


@pytest.mark.sumo
def test_headway_term_follows_the_leader_gap_in_sumo():
    overrides = {"episode": {"duration_s": 20.0}, "traffic": {"warmup_s": 60.0},
                 "reward": {"headway_weight": -1.0, "headway_s": 3.0}}
    with LanesimEnv("highway3/dense", overrides=overrides) as env:
        env.reset(seed=3)
        seen = []
        for _ in range(40):
            _, _, terminated, truncated, info = env.step(Action.FASTER)
            ego = env.unwrapped._ego  # the term's inputs, as SUMO reported them
            gap, speed = ego.leader_gap_m, ego.speed_mps
            want = 0.0
            if speed >= 2.0 and math.isfinite(gap):
                want = -max(0.0, 1.0 - max(gap, 0.0) / speed / 3.0)
            assert info["reward_terms"]["headway"] == pytest.approx(want)
            seen.append(want)
            if terminated or truncated:
                break
        assert min(seen) < 0.0  # dense traffic: the ego closed up on someone
