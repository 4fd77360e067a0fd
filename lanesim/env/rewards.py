"""Reward terms, each reported on its own in ``info["reward_terms"]``.

=============  ===============================================  ==============
term           value each decision                              default weight
=============  ===============================================  ==============
speed          weight × ego speed ÷ ego max speed               1.0
collision      penalty, once, when the ego is in a collision    −10
lane_change    cost per lane change the ego started             −0.05
lane_centre    weight × exp(−1.2·d), d = distance to the lane   0.1
               centre (AirSim cookbook); 0 below 2 m/s
refused        cost when a request is impossible or refused     0
headway        weight × max(0, 1 − h ÷ headway_s), h = gap to   0 (off),
               the leader ÷ ego speed; 0 with no leader within  headway_s 1.5
               the sensor range or below 2 m/s
=============  ===============================================  ==============

Why these defaults: the speed term dominates, so driving fast pays; the
collision penalty (−10) outweighs about twenty seconds of driving at full speed,
so a crash never pays; a small lane-change cost keeps the policy from weaving
without making overtakes a loss (an overtake gains far more speed reward than
0.05); the lane-centre term, small and zero when nearly stopped (so standing
still centred earns nothing), rewards finishing a lane change instead of
hovering between lanes. The headway term is off by default: it shapes an agent
that drives without SUMO's guard (``ego.safety = "none"``) to keep a gap it can
brake in, long before the collision penalty would teach it (the gap is SUMO's
leader distance: from the ego's front bumper plus its minimum gap to the
leader's rear).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lanesim.core.scenario import RewardConfig

TERMS = ("speed", "collision", "lane_change", "lane_centre", "refused", "headway")


@dataclass(frozen=True)
class DecisionOutcome:
    speed_mps: float
    max_speed_mps: float
    collided: bool
    lane_change_started: bool
    lane_centre_distance_m: float
    request_refused: bool
    leader_gap_m: float = math.inf  # inf: no leader within the sensor range


def reward_terms(cfg: RewardConfig, outcome: DecisionOutcome) -> dict[str, float]:
    centre = 0.0
    if outcome.speed_mps >= 2.0:
        centre = cfg.lane_centre_weight * math.exp(-1.2 * outcome.lane_centre_distance_m)
    headway = 0.0
    if cfg.headway_weight and outcome.speed_mps >= 2.0 and math.isfinite(outcome.leader_gap_m):
        seconds = max(outcome.leader_gap_m, 0.0) / outcome.speed_mps
        headway = cfg.headway_weight * max(0.0, 1.0 - seconds / cfg.headway_s)
    return {
        "speed": cfg.speed_weight * outcome.speed_mps / outcome.max_speed_mps,
        "collision": cfg.collision_penalty if outcome.collided else 0.0,
        "lane_change": cfg.lane_change_cost if outcome.lane_change_started else 0.0,
        "lane_centre": centre,
        "refused": cfg.refused_action_cost if outcome.request_refused else 0.0,
        "headway": headway,
    }
