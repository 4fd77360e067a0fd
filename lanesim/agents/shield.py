"""A safety layer for the DQN, read from its own sensor: which actions are safe now.

The DQN picks high-level actions; this layer removes the ones that would bring
the ego too close to another vehicle, as the safety layer of Mirchevska et al.
(2018, "High-level decision making for safe and reasonable autonomous lane
changing using reinforcement learning") does for lane changes. It is part of the
agent, not of the simulator: it sees only what the policy sees — the 360-ray
sensor's two newest frames and the ego vector — and SUMO's guard stays off
(``ego.safety = "none"``). Trained behind it, the network learns which of the
safe actions drive fastest.

From the rays' hit points (ego frame: ahead, right) the layer finds, in the
ego's lane and in each neighbouring lane, the nearest obstacle ahead and behind
and, from the frame before, how fast each gap closes: the larger of two
estimates, the same vehicle's hit points matched by position (whichever lane
it was in) and the band's nearest gap then and now; an obstacle not
seen before (and every obstacle at an episode's first decision, when the frames
repeat) is assumed to close at ``unseen_closing_mps``. Then, with the
ego's speed *v* and the next target speed *u* of an action:

* **ahead** (every action, in the lane it drives into): the gap left after one
  decision must still hold ``margin_m + u·reaction_s + u²/2b − v_l²/2B``, where
  *v_l* is the obstacle's speed (*v* − closing speed), *b* the ego's braking
  and *B* the hardest the obstacle may brake: the ego can stop behind it even
  if it brakes. SLOWER is always allowed (braking never shortens the gap ahead).
  While the ego's body reaches into a neighbouring lane (a lane change under
  way) IDLE and FASTER must be safe in both lanes.
* **ahead in the target lane** (lane changes): also at least ``margin_m +
  v·front_headway_s``, however fast that vehicle goes.
* **behind** (lane changes): a vehicle behind in the target lane, closing at
  *c*, must keep ``rear_headway_s`` at its speed and must not have to brake
  harder than ``yield_mps2`` to keep ``margin_m``:
  ``gap ≥ margin_m + (v + c)·rear_headway_s + c·reaction_s + c²/2·yield_mps2``.

Lane bands are ``lane_width_m`` wide around the ego's lane centre (the ego
vector's lateral offset), plus ``band_overlap_m`` into each neighbour. The
margin must exceed SUMO's minimum gap (2.5 m by default), below which SUMO
counts a collision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lanesim.core.config import check, option
from lanesim.env.actions import Action

#: Ego vector entries (lanesim.observe.stacks): speed ÷ max, target ÷ max, …, offset ÷ half width.
_SPEED, _TARGET, _OFFSET = 0, 1, 4
#: Lane bands: the ego's lane and its neighbours (right of the ego is positive).
_LEFT, _OWN, _RIGHT = -1, 0, 1


@dataclass(frozen=True)
class ShieldConfig:
    """The layer's assumptions; the defaults fit the bundled roads and vehicle types."""

    range_m: float = option(100.0, min=1.0, doc="the sensor's range (a reading × this = metres)")
    max_speed_mps: float = option(36.1, min=1.0, doc="the ego's top speed (ego vector ÷ this)")
    speed_step_mps: float = option(2.0, min=0.1, doc="FASTER/SLOWER change of the target speed")
    decision_s: float = option(0.5, min=0.01, doc="time between decisions (sensor frames)")
    lane_width_m: float = option(3.5, min=2.0, max=6.0, doc="lane width of the road")
    ego_half_length_m: float = option(2.5, min=0.5, doc="the ray origin (ego centre) to its "
                                      "bumpers")
    margin_m: float = option(4.0, min=0.0, doc="gap kept in every case (SUMO counts a "
                             "collision below its 2.5 m minimum gap)")
    reaction_s: float = option(0.5, min=0.0, doc="time before braking starts (one decision)")
    brake_mps2: float = option(4.0, min=0.5, doc="the ego's braking by SLOWER")
    other_brake_mps2: float = option(4.5, min=0.5, doc="hardest braking assumed of others")
    accel_mps2: float = option(2.6, min=0.1, doc="the ego's acceleration")
    yield_mps2: float = option(2.0, min=0.1, doc="braking a vehicle behind may be asked for "
                               "after a lane change")
    rear_headway_s: float = option(0.5, min=0.0, doc="time gap left to a vehicle behind in "
                                   "the target lane, at its speed")
    band_overlap_m: float = option(0.4, min=0.0, max=1.0, doc="how far a lane's band "
                                   "reaches into its neighbours")
    front_headway_s: float = option(0.5, min=0.0, doc="time gap (at the ego's speed) a "
                                    "lane change leaves to the vehicle ahead in the target lane")
    ego_half_width_m: float = option(0.9, min=0.3, doc="the ego's centre to its sides")
    match_m: float = option(12.0, min=0.5, doc="how far along the road an obstacle may have "
                            "moved between two frames and still be taken for the same")
    match_side_m: float = option(2.0, min=0.1, doc="the same, across the road (a vehicle's "
                                 "width plus a lane change's half second)")
    unseen_closing_mps: float = option(10.0, min=0.0, doc="closing speed assumed of an "
                                       "obstacle not seen in the frame before")

    def __post_init__(self) -> None:
        check(self, "shield")


class SafetyShield:
    """``mask(obs)``: which of the five actions are safe, from the sensor and ego vector."""

    def __init__(self, config: ShieldConfig | None = None, rays: int = 360) -> None:
        self.cfg = config or ShieldConfig()
        angles = np.radians(np.arange(rays) * (360.0 / rays))  # clockwise from the heading
        self._ahead, self._right = np.cos(angles), np.sin(angles)

    def points(self, rays: np.ndarray) -> np.ndarray:
        """(n, 2) hit points (ahead, right) in metres from the ego's centre."""
        seen = rays < 1.0
        dist = rays[seen] * self.cfg.range_m
        return np.stack([dist * self._ahead[seen], dist * self._right[seen]], axis=1)

    def nearest(self, points: np.ndarray, offset_m: float) -> dict[tuple[int, str], np.ndarray]:
        """Per lane band and side, the hit point nearest along the road (absent: none)."""
        # Lanes are counted from the ego lane's centre, which lies ``offset_m`` to the
        # ego's right (the ego vector's offset is positive to the left). A band reaches
        # ``band_overlap_m`` into its neighbours: far away the rays are a metre apart, and
        # a vehicle changing lanes may be hit only on its part in the lane it leaves.
        cfg = self.cfg
        across = points[:, 1] - offset_m
        out = {}
        for lane in (_LEFT, _OWN, _RIGHT):
            inside = np.abs(across - lane * cfg.lane_width_m) <= (cfg.lane_width_m / 2
                                                                  + cfg.band_overlap_m)
            for side, sign in (("ahead", 1.0), ("behind", -1.0)):
                mine = points[inside & (sign * points[:, 0] > 0)]
                if len(mine):
                    out[lane, side] = mine[np.argmin(np.abs(mine[:, 0]))]
        return out

    def gaps(self, rays: np.ndarray, offset_m: float) -> dict[tuple[int, str], float]:
        """Bumper-to-obstacle gaps (m) ahead and behind per lane band; inf where none."""
        found = self.nearest(self.points(rays), offset_m)
        return {(lane, side): self._gap(found, (lane, side))
                for lane in (_LEFT, _OWN, _RIGHT) for side in ("ahead", "behind")}

    def _gap(self, found: dict, key: tuple[int, str]) -> float:
        """The ego's bumper to the hit point of ``key`` in ``found``; inf where none."""
        if key not in found:
            return np.inf
        return max(abs(float(found[key][0])) - self.cfg.ego_half_length_m, 0.0)

    def _closing(self, point: np.ndarray, before: np.ndarray) -> float:
        """How fast (m/s) the obstacle at ``point`` comes nearer along the road: the hit
        of the frame before nearest to it, within ``match_m`` along and ``match_side_m``
        across, is taken as the same vehicle, whichever lane band it was in then (a
        vehicle cutting in keeps its speed). None found: ``unseen_closing_mps``."""
        cfg = self.cfg
        delta = before - point
        near = ((np.abs(delta[:, 0]) <= cfg.match_m) & (np.abs(delta[:, 1]) <= cfg.match_side_m)
                & (np.sign(before[:, 0]) == np.sign(point[0])))
        if not near.any():
            return cfg.unseen_closing_mps
        was = before[near][np.argmin(np.hypot(delta[near, 0], delta[near, 1]))]
        return float(np.clip((abs(was[0]) - abs(point[0])) / cfg.decision_s, -20.0, 20.0))

    def mask(self, sensor: np.ndarray, ego: np.ndarray) -> np.ndarray:
        """bool (5,) for one observation: ``sensor`` (stack, rays) ÷ range, ``ego`` vector."""
        cfg = self.cfg
        speed = float(ego[_SPEED]) * cfg.max_speed_mps
        target = float(ego[_TARGET]) * cfg.max_speed_mps
        offset = float(ego[_OFFSET]) * cfg.lane_width_m / 2
        now = self.nearest(self.points(sensor[-1]), offset)
        # An episode's first frames repeat the first reading: no motion is known yet, so
        # nothing is matched and every obstacle closes at ``unseen_closing_mps``.
        moving = len(sensor) > 1 and not np.array_equal(sensor[-1], sensor[-2])
        before = self.points(sensor[-2]) if moving else np.zeros((0, 2))
        banded = self.nearest(before, offset)

        def gap(key) -> float:
            return self._gap(now, key)

        def closing(key) -> float:
            # Two estimates, the larger kept: the same vehicle matched by position, and
            # the band's nearest gap then and now (wrong when a vehicle leaves or enters
            # the band, but never blind to a gap that shrinks).
            matched = self._closing(now[key], before)
            if key in banded:
                by_band = (abs(banded[key][0]) - abs(now[key][0])) / cfg.decision_s
                matched = max(matched, float(np.clip(by_band, -20.0, 20.0)))
            return matched

        def ahead_ok(lane: int, next_target: float) -> bool:
            if (lane, "ahead") not in now:
                return True
            lead = max(speed - closing((lane, "ahead")), 0.0)
            dt = cfg.decision_s
            # The ego's speed after one decision, within its acceleration limits.
            u = float(np.clip(next_target, speed - cfg.brake_mps2 * dt,
                              speed + cfg.accel_mps2 * dt))
            left = gap((lane, "ahead")) - (speed + u) / 2 * dt + lead * dt
            need = (cfg.margin_m + u * cfg.reaction_s + u * u / (2 * cfg.brake_mps2)
                    - lead * lead / (2 * cfg.other_brake_mps2))
            return left >= max(need, cfg.margin_m)

        def behind_ok(lane: int) -> bool:
            if (lane, "behind") not in now:
                return True
            c = max(closing((lane, "behind")), 0.0)
            return gap((lane, "behind")) >= (cfg.margin_m + (speed + c) * cfg.rear_headway_s
                                             + c * cfg.reaction_s + c * c / (2 * cfg.yield_mps2))

        # The lanes the ego's body is in: its own, and during a lane change (or off
        # centre) the one on the side it is off towards.
        occupied = [_OWN]
        if abs(offset) > cfg.lane_width_m / 2 - cfg.ego_half_width_m:
            occupied.append(_LEFT if offset > 0 else _RIGHT)
        step = cfg.speed_step_mps
        safe = np.zeros(len(Action), bool)
        safe[Action.SLOWER] = True
        safe[Action.IDLE] = all(ahead_ok(lane, target) for lane in occupied)
        faster = min(target + step, cfg.max_speed_mps)
        safe[Action.FASTER] = all(ahead_ok(lane, faster) for lane in occupied)
        for action, lane in ((Action.LANE_LEFT, _LEFT), (Action.LANE_RIGHT, _RIGHT)):
            safe[action] = (ahead_ok(lane, target) and behind_ok(lane) and gap((lane, "ahead"))
                            >= cfg.margin_m + speed * cfg.front_headway_s)
        return safe

    def masks(self, sensor: np.ndarray, ego: np.ndarray) -> np.ndarray:
        """bool (n, 5) for a batch: ``sensor`` (n, stack, rays), ``ego`` (n, k)."""
        return np.stack([self.mask(s, e) for s, e in zip(sensor, ego, strict=True)])


def shield_config_for(scenario) -> ShieldConfig:
    """The layer's settings for a :class:`~lanesim.core.scenario.Scenario`: its sensor range,
    the ego's top speed and speed step, the decision interval and the road's lane
    width (the median over its lanes)."""
    from lanesim.sim.network import RoadNetwork

    network = RoadNetwork(scenario.network_file)
    widths = [lane.width_m for edge in network.edges.values() for lane in edge.lanes]
    return ShieldConfig(range_m=scenario.observation.sensor_range_m,
                        max_speed_mps=scenario.ego.max_speed_mps,
                        speed_step_mps=scenario.ego.speed_step_mps,
                        decision_s=scenario.episode.decision_interval_s,
                        lane_width_m=float(np.median(widths)) if widths else 3.5)


def shielded(env_mask: np.ndarray, safe: np.ndarray) -> np.ndarray:
    """The actions both the env allows and the layer finds safe; SLOWER if none is."""
    both = np.asarray(env_mask, bool) & safe
    empty = ~both.any(axis=-1)
    both[..., Action.SLOWER] |= empty
    return both
