"""One ego's side of the environment: its episode from start to end.

An :class:`EgoEpisode` holds what belongs to one ego and not to the simulation:
its target speed, action mask, observation stacks, lane-detection monitor,
reward terms, KPI tracker and episode bookkeeping. The single-ego env
(:class:`~lanesim.env.lanesim_env.LanesimEnv`) has one; the many-ego simulation
(:mod:`lanesim.env.multi`) has one per ego and steps SUMO once for all of them. A
decision is :meth:`EgoEpisode.apply` (the action, before SUMO steps) then
:meth:`EgoEpisode.finish` (after it: observation, reward, end, info).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

import lanesim
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import Scenario
from lanesim.env.actions import LANE_DIRECTION, Action, EgoDriver, action_mask, parse_action
from lanesim.env.kpi import KpiTracker
from lanesim.env.rewards import TERMS, DecisionOutcome, reward_terms
from lanesim.observe.highway_types import RoadFrame, highway_parts
from lanesim.observe.lanes.monitor import LaneMonitor
from lanesim.observe.render import BirdsEyeRenderer, RenderOptions, gray, observation_renderer
from lanesim.observe.sensor import RaySensor
from lanesim.observe.stacks import DecisionView, build_parts
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import EgoState, Simulation, Snapshot, sumo_version

#: Episode-end reasons that terminate the episode, and those that truncate it (bootstrap).
TERMINAL = frozenset({"collision", "arrived"})
TRUNCATING = frozenset({"teleport", "error", "timeout"})
#: A lateral offset above this (m) means the ego is between lanes.
OFF_CENTRE_M = 0.05


class EgoViews:
    """What the egos of one scenario see through, made once and shared: the
    full-resolution frame renderer, the observation image's renderer (drawn at its own
    size), the ray sensor and the road frame; :meth:`parts` makes each ego's own
    observation parts (their frame stacks are per ego)."""

    def __init__(self, scenario: Scenario, network: RoadNetwork, route: tuple[str, ...],
                 render_options: RenderOptions | None = None) -> None:
        self.scenario = scenario
        obs = scenario.observation
        self.renderer = BirdsEyeRenderer(network, dataclasses.replace(
            render_options or RenderOptions(), size_px=obs.render_size_px,
            metres_per_pixel=obs.metres_per_pixel))
        # The observation image is drawn at its own size; the full frame only when a
        # video, render() or lane detection asks for it.
        self.image_renderer = (observation_renderer(
            network, self.renderer.options, obs.image_size_px, obs.image_across_m,
            obs.image_along_m, obs.image_ahead_fraction) if obs.image else None)
        self.sensor = RaySensor(range_m=obs.sensor_range_m, road_edges=obs.sensor_road_edges,
                                network=network)
        self.road_frame = RoadFrame(network, route)

    def parts(self) -> list:
        """A fresh set of the scenario's observation parts for one ego."""
        sc = self.scenario
        parts = build_parts(sc.observation, self.observation_image, self.sensor) + \
            highway_parts(sc.observation, self.road_frame, sc.episode.decision_interval_s,
                          sc.ego.speed_step_mps)
        if not parts:
            raise LanesimError(str(sc.source or sc.name), "[observation] enables no part",
                               "set at least one of image, sensor, ego, kinematics, "
                               "occupancy_grid, time_to_collision to true")
        return parts

    def observation_image(self, view: DecisionView) -> np.ndarray:
        return gray(self.image_renderer.render(view.ego, view.snapshot.neighbours))

    def share_with(self, egos: int) -> None:
        """The renderers serve ``egos`` egos: one road mosaic kept per ego."""
        for renderer in (self.renderer, self.image_renderer):
            if renderer is not None:
                renderer.tiles.mosaics_kept = egos + 1


class EgoEpisode:
    """One ego's episode: what it does, sees, earns and how it ends.

    ``parts`` are its observation parts (stateful frame stacks, its own);
    ``lane_width_m`` maps lane ids to widths; ``lane_monitor`` runs lane detection
    on its frames when the scenario asks for it.
    """

    def __init__(self, ego_id: str, scenario: Scenario, network: RoadNetwork,
                 route: tuple[str, ...], driver: EgoDriver, parts: list,
                 renderer: BirdsEyeRenderer, lane_width_m: dict[str, float],
                 lane_monitor: LaneMonitor | None = None) -> None:
        self.ego_id, self.scenario, self.network, self.route = ego_id, scenario, network, route
        self.driver, self.parts, self.renderer = driver, parts, renderer
        self.lane_width_m, self.lane_monitor = lane_width_m, lane_monitor
        self.snap: Snapshot | None = None
        self.ego: EgoState | None = None
        self.done = True
        self._frame: np.ndarray | None = None

    # -- the episode ----------------------------------------------------------

    def begin(self, snap: Snapshot, sim: Simulation, sumo_seed: int, lane_count: int,
              wall_start: float | None = None) -> tuple[dict, dict[str, Any]]:
        """Start the episode from the ego's first snapshot: its first observation and info."""
        sc = self.scenario
        self.sumo_seed = sumo_seed
        self._wall_start = time.perf_counter() if wall_start is None else wall_start
        self.snap, self.ego = snap, snap.ego
        self._frame = None
        if self.lane_monitor is not None:
            self.lane_monitor.reset()
        self.target_speed_mps = min(snap.ego.speed_mps, sc.ego.max_speed_mps)
        if self.driver.agent_drives:
            sim.set_target_speed(self.target_speed_mps, self.ego_id)
        self.lane_count = lane_count
        self.kpi = KpiTracker(self.network, self.route)
        self.kpi.start(snap)
        self.steps = 0
        self.last_action, self.last_reward = "-", 0.0
        self.episode_return = 0.0
        self.term_sums = dict.fromkeys(TERMS, 0.0)
        self.done = False
        view = self.view()
        observation = {p.key: p.reset(view) for p in self.parts}
        return observation, self.info(view, {})

    def apply(self, action, sim: Simulation) -> tuple[int, dict[str, bool]]:
        """Check and send ``action`` to SUMO (before it steps): the lane-change
        direction asked for (0 for none) and the decision's flags."""
        if self.done:
            raise LanesimError("env", "step() after the episode ended", "call reset() first")
        parsed = parse_action(action)
        if parsed is None:
            raise LanesimError("env", f"action {action!r} is not in Discrete(5)",
                               "use 0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER, 4 SLOWER")
        self._before, self._action = self.ego, parsed
        flags = {"invalid_action": False, "refused": False, "lane_change_started": False}
        direction = self._send(parsed, flags, sim) if self.driver.agent_drives else 0
        return direction, flags

    def finish(self, snap: Snapshot, direction: int, flags: dict[str, bool]
               ) -> tuple[dict, float, bool, bool, dict[str, Any]]:
        """After SUMO stepped: the ego's observation, reward, terminated, truncated, info."""
        self.snap = snap
        self._frame = None
        if snap.ego is not None:
            self.ego = snap.ego
            if not snap.ego.road_id.startswith(":") and snap.ego.road_id in self.network.edges:
                self.lane_count = self.network.edges[snap.ego.road_id].lane_count
        self.kpi.update(snap)
        self.steps += 1
        self._note_lane_change(self._before, direction, flags)
        terms = self._reward_terms(snap, flags)
        reward = float(sum(terms.values()))
        self.episode_return += reward
        self.last_action, self.last_reward = self._action.name, reward
        for k, v in terms.items():
            self.term_sums[k] += v
        reason = self.end_reason(snap)
        terminated, truncated = reason in TERMINAL, reason in TRUNCATING
        view = self.view()
        observation = {p.key: p.observe(view) for p in self.parts}
        info = self.info(view, flags)
        info["reward_terms"] = terms
        if reason is not None:
            self.done = True
            info["reason"] = reason
            info["kpi"] = self.kpi_row(reason)
        return observation, reward, terminated, truncated, info

    # -- the parts of a decision ----------------------------------------------

    def _send(self, action: Action, flags: dict, sim: Simulation) -> int:
        """The agent's action: a lane-change request (its direction, 0 for none) or a
        new target speed; an impossible lane change is an IDLE, flagged."""
        sc = self.scenario
        if action in LANE_DIRECTION:
            if self.mask()[action]:
                direction = LANE_DIRECTION[action]
                sim.change_lane(direction, sc.episode.decision_interval_s, self.ego_id)
                return direction
            flags["invalid_action"] = True
        elif action in (Action.FASTER, Action.SLOWER):
            step = sc.ego.speed_step_mps if action == Action.FASTER else -sc.ego.speed_step_mps
            self.target_speed_mps = min(max(self.target_speed_mps + step, 0.0),
                                        float(sc.ego.max_speed_mps))
            sim.set_target_speed(self.target_speed_mps, self.ego_id)
        return 0

    def _note_lane_change(self, before: EgoState, direction: int, flags: dict) -> None:
        """Flag a lane change that started this decision, and a request SUMO refused."""
        ego = self.ego
        if direction:
            started = lane_change_started(before, ego, direction)
            flags["lane_change_started"] = started
            flags["refused"] = not started
        elif not self.driver.agent_drives:
            flags["lane_change_started"] = (ego.lane_id != before.lane_id
                                            and ego.road_id == before.road_id)

    def _reward_terms(self, snap: Snapshot, flags: dict) -> dict[str, float]:
        sc, ego = self.scenario, self.ego
        return reward_terms(sc.reward, DecisionOutcome(
            speed_mps=ego.speed_mps, max_speed_mps=sc.ego.max_speed_mps,
            collided=bool(snap.collisions), lane_change_started=flags["lane_change_started"],
            lane_centre_distance_m=abs(ego.lateral_offset_m),
            request_refused=flags["refused"] or flags["invalid_action"],
            leader_gap_m=ego.leader_gap_m))

    def end_reason(self, snap: Snapshot) -> str | None:
        """Why the episode ends after this decision (None: it goes on). A crash or the
        route's end terminates it; a teleport, a vanished ego or the time limit truncate it."""
        if snap.collisions:
            return "collision"
        if snap.ego_arrived:
            return "arrived"
        if snap.ego_teleported:
            return "teleport"
        if snap.ego is None:
            return "error"  # the ego vanished without SUMO saying why
        if snap.time_s - self.kpi.start_time_s >= self.scenario.episode.duration_s - 1e-9:
            return "timeout"
        return None

    # -- what it sees ---------------------------------------------------------

    def in_lane_change(self) -> bool:
        return abs(self.ego.lateral_offset_m) > OFF_CENTRE_M

    def mask(self) -> np.ndarray:
        if not self.driver.agent_drives:
            mask = np.zeros(len(Action), dtype=np.int8)
            mask[Action.IDLE] = 1
            return mask
        return action_mask(self.ego.lane_index, self.lane_count, self.in_lane_change(),
                           self.target_speed_mps, self.scenario.ego.max_speed_mps)

    def view(self) -> DecisionView:
        detection = (self.lane_monitor.observe(self.frame(), self.ego)
                     if self.lane_monitor is not None else None)
        return DecisionView(
            snapshot=self.snap, ego=self.ego, target_speed_mps=self.target_speed_mps,
            max_speed_mps=self.scenario.ego.max_speed_mps, lane_count=self.lane_count,
            lane_width_m=self.lane_width_m.get(self.ego.lane_id, 3.2),
            lane_change_in_progress=self.in_lane_change(), frame=self.frame,
            detection=detection)

    def frame(self) -> np.ndarray:
        """The ego's current full-resolution RGB frame (cached until the next step)."""
        if self._frame is None:
            self._frame = self.renderer.render(self.ego, self.snap.neighbours)
        return self._frame

    def info(self, view: DecisionView, flags: dict) -> dict[str, Any]:
        info = {
            "action_mask": self.mask(), "time_s": self.snap.time_s,
            "speed_mps": self.ego.speed_mps, "target_speed_mps": self.target_speed_mps,
            "lane_index": self.ego.lane_index, "sumo_seed": self.sumo_seed, **flags,
        }
        if self.lane_monitor is not None:
            info["lane_detection"] = self.lane_monitor.info()
        return info

    def kpi_row(self, reason: str) -> dict[str, Any]:
        row: dict[str, Any] = {"scenario": self.scenario.name, "seed": self.sumo_seed}
        row.update(self.kpi.row())
        row.update({
            "reason": reason, "steps": self.steps,
            "sim_time_s": round(self.kpi.elapsed_s, 6), "return": self.episode_return,
            **{f"reward_{k}": v for k, v in self.term_sums.items()},
            "safety": self.scenario.ego.safety if self.driver.agent_drives else "sumo",
            "wall_time_s": time.perf_counter() - self._wall_start,
            "sumo_version": sumo_version(), "lanesim_version": lanesim.__version__,
        })
        if self.lane_monitor is not None:
            row.update(self.lane_monitor.kpi())
        return row


def lane_change_started(before: EgoState, after: EgoState, direction: int) -> bool:
    """Did the ego move sideways towards ``direction`` (+1 left) during the decision?"""
    if after.road_id == before.road_id and after.lane_index != before.lane_index:
        return True
    moved = after.lateral_offset_m - before.lateral_offset_m
    return math.copysign(1.0, moved) == direction and abs(moved) > OFF_CENTRE_M
