"""The DQN's safety layer on hand-made scenes, read through the real ray sensor."""

from __future__ import annotations

import numpy as np
import pytest

from lanesim.agents.shield import SafetyShield, ShieldConfig, shielded
from lanesim.core.errors import LanesimError
from lanesim.env.actions import Action
from lanesim.observe.sensor import RaySensor
from tests.scene import ego_at, relative, vehicles

LANE_M = 3.5
SENSOR = RaySensor()
SHIELD = SafetyShield(ShieldConfig(lane_width_m=LANE_M))
EGO = ego_at((0.0, 0.0), 0.0, speed_mps=25.0)  # heading north, its centre at the origin


def frame(*cars) -> np.ndarray:
    """Sensor reading with cars at (ahead_m, left_m) of the ego's centre (5 m × 1.8 m)."""
    nb = vehicles(*[(relative(EGO, ahead, left), 0.0, 5.0, 1.8) for ahead, left in cars])
    return SENSOR.read(EGO, nb) if cars else SENSOR.read(EGO)


def ego_vector(speed_mps: float, left_of_centre_m: float = 0.0) -> np.ndarray:
    """The env's ego vector: speed and target speed ÷ 36.1 m/s, middle of 3 lanes, lateral
    offset ÷ half the lane width."""
    return np.array([speed_mps / 36.1, speed_mps / 36.1, 0.5, 3 / 8,
                     left_of_centre_m / (LANE_M / 2), 0.0], np.float32)


#: A car three lanes to the left, behind: outside every band the layer looks at.
#: Added to the frame before, it keeps two frames of standing traffic from being equal
#: (equal frames mean an episode's first decision, when no motion is known).
FAR = (-40.0, 3 * LANE_M)


def safe(cars, before=None, speed_mps=25.0, left_of_centre_m=0.0, first=False
         ) -> dict[str, bool]:
    """The layer's verdict per action: ``cars`` now and ``before`` (default: the same
    places, i.e. holding their distance) half a second earlier, as (ahead_m, left_m)."""
    now = frame(*cars)
    earlier = now if first else frame(*(cars if before is None else before), FAR)
    assert first or not np.array_equal(earlier, now)  # FAR is seen, not hidden
    mask = SHIELD.mask(np.stack([earlier, now]), ego_vector(speed_mps, left_of_centre_m))
    return {a.name: bool(mask[a]) for a in Action}


def test_open_road_every_action_is_safe():
    assert all(safe([]).values())


def test_gaps_per_lane_from_the_rays():
    gaps = SHIELD.gaps(frame((30.0, 0.0), (-20.0, LANE_M), (12.0, -LANE_M)), 0.0)
    # Bumper to bumper: centres 30 m apart, half lengths 2.5 + 2.5.
    assert gaps[0, "ahead"] == pytest.approx(25.0, abs=0.3)
    assert gaps[-1, "behind"] == pytest.approx(15.0, abs=0.3)  # left lane, behind
    assert gaps[1, "ahead"] == pytest.approx(7.0, abs=0.3)     # right lane, ahead
    assert gaps[0, "behind"] == np.inf and gaps[-1, "ahead"] == np.inf


def test_close_leader_at_the_same_speed_leaves_only_braking():
    # 10 m bumper gap at 25 m/s: far under the 4 m + 12.5 m + braking-difference need.
    got = safe([(15.0, 0.0)])
    assert got["SLOWER"] and not got["IDLE"] and not got["FASTER"]


def test_far_leader_at_the_same_speed_is_safe():
    got = safe([(80.0, 0.0)])
    assert got["IDLE"] and got["FASTER"]


def test_a_closing_leader_needs_more_room_than_a_steady_one():
    # 40 m gap: enough at equal speeds; closing at 10 m/s (gap 45 → 40 in 0.5 s) it is not.
    assert safe([(45.0, 0.0)], before=[(45.0, 0.0)])["IDLE"]
    assert not safe([(45.0, 0.0)], before=[(50.0, 0.0)])["IDLE"]


def test_a_car_cutting_in_keeps_the_speed_it_had_in_its_lane():
    # Half a second ago 40 m ahead, straddling the lane line on the left; now 35 m ahead
    # in the ego's lane: matched by position, it closes at 10 m/s (a steady car would
    # be safe there).
    cut_in = safe([(35.0, 0.5)], before=[(40.0, 1.5)])
    steady = safe([(35.0, 0.5)], before=[(35.0, 1.5)])
    assert steady["IDLE"] and not cut_in["IDLE"] and cut_in["SLOWER"]


def test_an_obstacle_not_seen_before_is_taken_to_close():
    # 40 m ahead: safe when it was there before at the same place; out of nowhere it is
    # assumed to close at unseen_closing_mps (10 m/s), and that is not safe.
    assert safe([(45.0, 0.0)], before=[(45.0, 0.0)])["IDLE"]
    assert not safe([(45.0, 0.0)], before=[])["IDLE"]


def test_half_in_the_next_lane_both_lanes_must_be_clear_ahead():
    # A car 12 m ahead on the left lane's centre line. Centred in its lane the ego may go
    # on; 1 m left of its lane's centre (a lane change under way) its body reaches into
    # the left lane, whose centre is then 2.5 m to its left, so it must brake.
    assert safe([(12.0, LANE_M)])["IDLE"]
    off = safe([(12.0, LANE_M - 1.0)], left_of_centre_m=1.0)
    assert not off["IDLE"] and not off["FASTER"] and off["SLOWER"]


def test_no_lane_change_into_a_car_alongside():
    got = safe([(0.0, LANE_M)])  # a car right beside, in the left lane
    assert not got["LANE_LEFT"] and got["LANE_RIGHT"] and got["IDLE"]


def test_lane_change_waits_for_a_fast_car_behind():
    # 30 m behind in the right lane: fine at equal speeds, not when it closes at 10 m/s.
    assert safe([(-35.0, -LANE_M)])["LANE_RIGHT"]
    assert not safe([(-35.0, -LANE_M)], before=[(-40.0, -LANE_M)])["LANE_RIGHT"]
    # A car 8 m behind is too close even at equal speeds (rear time gap 0.5 s × 25 m/s).
    assert not safe([(-13.0, -LANE_M)])["LANE_RIGHT"]


def test_shielded_keeps_the_env_mask_and_falls_back_to_braking():
    env_mask = np.array([False, True, True, True, True])  # no lane to the left
    layer = np.array([True, False, True, False, True])
    assert shielded(env_mask, layer).tolist() == [False, False, True, False, True]
    none = shielded(np.array([True, True, True, True, False]), np.zeros(5, bool))
    assert none.tolist() == [False, False, False, False, True]
    batch = shielded(np.ones((2, 5), bool), np.array([[1, 0, 0, 0, 0], [0] * 5], bool))
    assert batch.tolist() == [[True, False, False, False, False],
                              [False, False, False, False, True]]


@pytest.mark.parametrize(("key", "value"), [("margin_m", -1.0), ("lane_width_m", 1.0),
                                            ("brake_mps2", 0.0)])
def test_bad_settings_are_refused(key, value):
    with pytest.raises(LanesimError, match=key):
        ShieldConfig(**{key: value})


@pytest.mark.sumo
def test_trained_behind_the_layer_the_checkpoint_drives_behind_it(tmp_path):
    """A real (tiny) run with the layer: the checkpoint records its settings, and the
    policy it loads as never picks an action the layer forbids, in real SUMO."""
    from lanesim.agents.dqn.checkpoint import load_checkpoint
    from lanesim.agents.dqn.config import DQNConfig
    from lanesim.agents.dqn.policy import load_policy, policy_overrides
    from lanesim.agents.dqn.train import train
    from lanesim.env import LanesimEnv
    from tests.roads import short_highway3_scenario

    scenario = short_highway3_scenario(tmp_path, 1200, 20, 15)
    cfg = DQNConfig(scenario=scenario, obs="sensor", total_steps=120, learning_starts=40,
                    buffer_size=500, batch_size=8, target_update_steps=40,
                    checkpoint_every=120, test_episodes=0, seed=3, safety="none",
                    shield=True)
    ckpt = train(cfg, tmp_path / "run", quiet=True, log=lambda *_: None)
    state = load_checkpoint(ckpt)
    assert state["shield"]["lane_width_m"] == pytest.approx(3.5)  # the road's lanes
    assert state["shield"]["decision_s"] == pytest.approx(0.5)
    overrides = policy_overrides(str(ckpt))
    overrides.setdefault("ego", {})["safety"] = "none"
    with LanesimEnv(scenario, overrides=overrides) as env:
        policy = load_policy(str(ckpt), env.observation_space)
        layer = SafetyShield(ShieldConfig(**state["shield"]))
        obs, info = env.reset(seed=5)
        forbidden = 0
        for _ in range(30):
            allowed = shielded(info["action_mask"], layer.mask(obs["sensor"], obs["ego"]))
            action = policy.act(obs, info)
            assert allowed[action]
            forbidden += int((~allowed).sum())
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        assert forbidden > 0  # dense traffic: the layer had something to forbid


def test_the_layer_needs_the_sensor():
    from lanesim.agents.dqn.config import DQNConfig

    with pytest.raises(LanesimError, match="shield = True is not allowed"):
        DQNConfig(obs="kinematics", shield=True)


def test_a_car_alongside_is_not_taken_for_the_leader_of_the_frame_before():
    # Leader 15 m ahead (gap 10 m) at the same speed, and a car alongside in the right
    # lane, both in both frames: the leader is matched to itself (closing 0), not to the
    # nearer car alongside (which would read as a leader pulling away at 20 m/s).
    got = safe([(15.0, 0.0), (0.0, -LANE_M)])
    assert not got["IDLE"] and not got["FASTER"]


def test_at_the_first_decision_every_obstacle_is_taken_to_close():
    # Repeated frames (the episode's first decision): the car 30 m behind in the right
    # lane may be fast, so no lane change there yet; with motion known it is fine.
    assert safe([(-35.0, -LANE_M)])["LANE_RIGHT"]
    assert not safe([(-35.0, -LANE_M)], first=True)["LANE_RIGHT"]


def test_no_lane_change_right_behind_a_car_however_fast_it_pulls_away():
    # 10 m ahead in the left lane (gap 5 m) and pulling away at 10 m/s: no braking would
    # be needed, but a lane change must leave margin + 0.5 s × 25 m/s = 16.5 m ahead.
    assert not safe([(10.0, LANE_M)], before=[(5.0, LANE_M)])["LANE_LEFT"]
    assert safe([(25.0, LANE_M)], before=[(20.0, LANE_M)])["LANE_LEFT"]
