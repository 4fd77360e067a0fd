"""The lanesim Gymnasium environment: drive the ego through SUMO traffic.

``LanesimEnv`` is registered as ``lanesim/Highway-v0`` (``highway3/dense``),
``lanesim/HighwayCurved-v0``, ``lanesim/OnRamp-v0`` and ``lanesim/LaneDrop-v0``;
any scenario file works with ``gymnasium.make("lanesim/Highway-v0",
scenario="my/scenario.toml")``.

**Action space** — ``Discrete(5)``, highway-env's ``DiscreteMetaAction`` order:

===  ==========  ===========================================================
 0   LANE_LEFT   lane change to the left (takes ``lane_change_duration_s``)
 1   IDLE        keep lane and target speed
 2   LANE_RIGHT  lane change to the right
 3   FASTER      target speed + ``ego.speed_step_mps`` (at most ego max speed)
 4   SLOWER      target speed − ``ego.speed_step_mps`` (at least 0)
===  ==========  ===========================================================

Each action holds for ``episode.decision_interval_s`` (default 0.5 s = one SUMO
step of 0.5 s; the fidelity reference, ``episode.reference = true``, runs 5 steps
of 0.1 s). A lane change to a lane that does not exist (or while one is in
progress) is an IDLE, flagged ``info["invalid_action"]``; ``info["action_mask"]``
says which actions are possible. With ``ego.safety = "sumo"`` SUMO's safe-speed
and lane-change checks stay on: the ego never drives into a gap that is not
there, and an unsafe lane change is refused (``info["refused"]``). With
``"none"`` commands are executed as given (only the car's acceleration limits
hold), so collisions happen and end the episode.

**Observation space** — a ``Dict`` of the parts ``[observation]`` enables
(see :mod:`lanesim.observe.stacks` for the table): ``image`` uint8 ``(stack, H,
W)``, ``sensor`` float32 ``(stack, 360)``, ``ego`` float32 vector; and
highway-env's types with its meaning and normalisation
(:mod:`lanesim.observe.highway_types`): ``kinematics`` float32 ``(N, F)``,
``occupancy_grid`` float32 ``(F, nx, ny)``, ``time_to_collision`` float32
``(3, 3, horizon ÷ decision interval)``.

**Lane detection** — with ``[observation] lane_detection = true`` the
bird's-eye detector (:mod:`lanesim.observe.lanes`) runs on every decision's
full-resolution frame; its estimate (lane index, offset, confidence) joins the
``ego`` vector, ``info["lane_detection"]`` has the estimate and its score
against the network's true lanes, the KPI row gets the episode's detection
accuracy, and ``render()`` draws detected (magenta) over true (green) boundaries.

**Rewards** — the sum of the terms in :mod:`lanesim.env.rewards` (speed, collision,
lane change, lane centre, refused), each reported in ``info["reward_terms"]``.

**Starting state** — background traffic that has run ``traffic.warmup_s``:
with ``episode.reset = "warm_state"`` (the default) a cached warmed-up SUMO
state (:mod:`lanesim.sim.warm_states`) loaded with ``--seed`` = the ``reset`` seed (or
one drawn from ``self.np_random``); with ``"warmup"`` the warm-up simulated
from that seed. Then the ego enters on its route at ``ego.depart_pos_m`` on
``ego.start_lane`` (random lanes are drawn from ``self.np_random``) at the
highest safe speed. With ``[traffic] window`` SUMO then keeps only the ego's
surroundings (:mod:`lanesim.sim.window`).

**Episode end** — *terminated* on a collision (``reason="collision"``) or when
the ego reaches its route's end (``"arrived"``); *truncated* at
``episode.duration_s`` after the ego entered (``"timeout"``) or if SUMO
teleports the ego (``"teleport"``). The final step's ``info["kpi"]`` is the
episode's KPI row (:mod:`lanesim.env.kpi`).

**Arguments** — ``scenario`` (bundled name, file path or :class:`Scenario`),
``render_mode`` (``None`` or ``"rgb_array"``: the full-resolution RGB frame),
``backend`` (``"auto"``, the default: libsumo for the first env of a process,
TraCI with one warning for any further env open at the same time, so an
evaluation env or ``check_env``'s render check works beside a training env;
or ``"libsumo"`` / ``"traci"`` explicitly), ``gui`` (sumo-gui, TraCI only),
``ego_driver`` (``"agent"``; ``"sumo"``: SUMO's Krauss + LC2013 drive the ego and
actions are ignored; ``"sumo_keep_lane"``: SUMO's speed control, no
discretionary lane changes), ``overrides`` (``{section: {key: value}}`` merged
into the scenario), ``render_options`` (how frames look, e.g.
``RenderOptions(augment=...)`` for worn paint, noise and shadows; frame size and
scale still come from ``[observation]``).

**Version history** — v0: first release.
"""

from __future__ import annotations

import dataclasses
import math
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import lanesim
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import Scenario, load_scenario
from lanesim.env.actions import LANE_DIRECTION, Action, EgoDriver, action_mask, parse_action
from lanesim.env.kpi import KpiTracker
from lanesim.env.rewards import TERMS, DecisionOutcome, reward_terms
from lanesim.observe.highway_types import RoadFrame, highway_parts
from lanesim.observe.hud import HudState, draw_hud
from lanesim.observe.lanes.monitor import LaneMonitor
from lanesim.observe.render import BirdsEyeRenderer, RenderOptions, gray, observation_renderer
from lanesim.observe.sensor import RaySensor
from lanesim.observe.stacks import DecisionView, build_parts
from lanesim.sim.episode_start import TrafficStart
from lanesim.sim.network import RoadNetwork
from lanesim.sim.route import RouteCoordinates
from lanesim.sim.sumo import EgoState, Simulation, Snapshot, sumo_version
from lanesim.sim.traffic import EGO_TYPE_ID, ego_route
from lanesim.sim.window import TrafficWindow

EGO_ID = "ego"
SUMO_SEED_RANGE = 2**31 - 1
EGO_DRIVERS = tuple(EgoDriver)
#: Episode-end reasons that terminate the episode, and those that truncate it (bootstrap).
_TERMINAL = frozenset({"collision", "arrived"})
_TRUNCATING = frozenset({"teleport", "error", "timeout"})
#: A lateral offset above this (m) means the ego is between lanes.
_OFF_CENTRE_M = 0.05


@lru_cache(maxsize=8)
def _network(path: Path) -> RoadNetwork:
    # Parsing a network takes a while; envs in one process share it.
    return RoadNetwork(path)


class LanesimEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, scenario: str | Path | Scenario = "highway3/dense",
                 render_mode: str | None = None, backend: str = "auto",
                 gui: bool = False, ego_driver: str = "agent",
                 overrides: dict | None = None,
                 render_options: RenderOptions | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise LanesimError("render_mode", f"unsupported render mode {render_mode!r}",
                               "use None or 'rgb_array'")
        if ego_driver not in EGO_DRIVERS:
            raise LanesimError("ego_driver", f"unknown ego driver {ego_driver!r}",
                               f"use one of {', '.join(EGO_DRIVERS)}")
        if isinstance(scenario, Scenario):
            self.scenario = scenario.replace(**overrides) if overrides else scenario
        else:
            self.scenario = load_scenario(scenario, overrides)
        sc = self.scenario
        self.render_mode = render_mode
        self.ego_driver = EgoDriver(ego_driver)
        self.metadata = {**self.metadata,
                         "render_fps": round(1.0 / sc.episode.decision_interval_s)}
        self.network = _network(sc.network_file)
        self.route = ego_route(sc, self.network)
        obs = sc.observation
        self.renderer = BirdsEyeRenderer(self.network, dataclasses.replace(
            render_options or RenderOptions(), size_px=obs.render_size_px,
            metres_per_pixel=obs.metres_per_pixel))
        # The observation image is drawn at its own size; the full frame only when a
        # video, render() or lane detection asks for it.
        self._image_renderer = (observation_renderer(
            self.network, self.renderer.options, obs.image_size_px, obs.image_across_m,
            obs.image_along_m, obs.image_ahead_fraction) if obs.image else None)
        self.lane_monitor = (LaneMonitor(self.network, self.renderer) if obs.lane_detection
                             else None)
        self.sensor = RaySensor(range_m=obs.sensor_range_m, road_edges=obs.sensor_road_edges,
                                network=self.network)
        self.road_frame = RoadFrame(self.network, self.route)
        self._parts = build_parts(obs, self._observation_image, self.sensor) + highway_parts(
            obs, self.road_frame, sc.episode.decision_interval_s, sc.ego.speed_step_mps)
        if not self._parts:
            raise LanesimError(str(sc.source or sc.name), "[observation] enables no part",
                               "set at least one of image, sensor, ego, kinematics, "
                               "occupancy_grid, time_to_collision to true")
        self.observation_space = spaces.Dict({p.key: p.space() for p in self._parts})
        self.action_space = spaces.Discrete(len(Action))
        self._lane_width_m = {lane.id: lane.width_m for e in self.network.edges.values()
                              for lane in e.lanes}
        self._lane_width_m.update({lane.id: lane.width_m for lane in self.network.internal_lanes})
        self._sim = Simulation(backend=backend, gui=gui)
        self._window = (TrafficWindow(self.network, RouteCoordinates(self.network, self.route),
                                      sc.window, keep_out_m=obs.reach_m + 20.0)
                        if sc.window is not None else None)
        self._traffic = TrafficStart(sc, self.network, self.route, self._window)
        self._snap: Snapshot | None = None
        self._ego: EgoState | None = None
        self._frame: np.ndarray | None = None
        self._done = True

    # -- episode -------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sc = self.scenario
        # SUMO's --seed is a 32-bit int: larger seeds are folded into its range.
        self.sumo_seed = int(seed) % SUMO_SEED_RANGE if seed is not None else int(
            self.np_random.integers(0, SUMO_SEED_RANGE))
        self._wall_start = time.perf_counter()
        ghosts = self._traffic.begin(self._sim, self.sumo_seed)
        first_edge = self.network.edges[self.route[0]]
        if sc.ego.start_lane == "random":
            lane = int(self.np_random.integers(0, first_edge.lane_count))
        else:
            lane = int(sc.ego.start_lane)
            if lane >= first_edge.lane_count:
                raise LanesimError(str(sc.source or sc.name),
                                   f"ego.start_lane = {lane} but edge '{first_edge.id}' has "
                                   f"{first_edge.lane_count} lanes", "use a smaller index")
        depart = self._traffic.depart_m(first_edge)
        snap = self._sim.add_ego(EGO_ID, self.route, EGO_TYPE_ID, lane, depart,
                                 context_range_m=max(sc.observation.reach_m, 100.0))
        self._sim.set_control(self.ego_driver.control_mode(sc.ego.safety))
        if self._window is not None:
            self._window.start(self._sim, EGO_ID, snap.ego, snap.time_s, ghosts)
        self._snap, self._ego = snap, snap.ego
        self._frame = None
        if self.renderer.options.augment.per_frame:  # only then: default runs draw as before
            self.renderer.reseed(int(self.np_random.integers(0, 2**32)))
            if self._image_renderer is not None:
                self._image_renderer.reseed(int(self.np_random.integers(0, 2**32)))
        if self.lane_monitor is not None:
            self.lane_monitor.reset()
        self.target_speed_mps = min(snap.ego.speed_mps, sc.ego.max_speed_mps)
        if self.ego_driver.agent_drives:
            self._sim.set_target_speed(self.target_speed_mps)
        self._lane_count = first_edge.lane_count
        self.kpi = KpiTracker(self.network, self.route)
        self.kpi.start(snap)
        self._steps = 0
        self._last_action, self._last_reward = "-", 0.0
        self._return = 0.0
        self._term_sums = dict.fromkeys(TERMS, 0.0)
        self._done = False
        view = self._view()
        observation = {p.key: p.reset(view) for p in self._parts}
        return observation, self._info(view, {})

    def step(self, action):
        if self._done:
            raise LanesimError("env", "step() after the episode ended", "call reset() first")
        parsed = parse_action(action)
        if parsed is None:
            raise LanesimError("env", f"action {action!r} is not in Discrete(5)",
                               "use 0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER, 4 SLOWER")
        sc, action = self.scenario, parsed
        before = self._ego
        flags = {"invalid_action": False, "refused": False, "lane_change_started": False}
        direction = self._apply(action, flags) if self.ego_driver.agent_drives else 0
        snap = self._sim.advance(sc.steps_per_decision)
        if self._window is not None and snap.ego is not None:
            self._window.maintain(snap.ego, snap.time_s)
        self._snap = snap
        self._frame = None
        if snap.ego is not None:
            self._ego = snap.ego
            if not snap.ego.road_id.startswith(":"):
                self._lane_count = self.network.edges[snap.ego.road_id].lane_count \
                    if snap.ego.road_id in self.network.edges else self._lane_count
        self.kpi.update(snap)
        self._steps += 1
        self._note_lane_change(before, direction, flags)
        terms = self._reward_terms(snap, flags)
        reward = float(sum(terms.values()))
        self._return += reward
        self._last_action, self._last_reward = action.name, reward
        for k, v in terms.items():
            self._term_sums[k] += v
        reason = self._end_reason(snap)
        terminated, truncated = reason in _TERMINAL, reason in _TRUNCATING
        view = self._view()
        observation = {p.key: p.observe(view) for p in self._parts}
        info = self._info(view, flags)
        info["reward_terms"] = terms
        if reason is not None:
            self._done = True
            info["reason"] = reason
            info["kpi"] = self._kpi_row(reason)
        return observation, reward, terminated, truncated, info

    # -- the parts of a step ------------------------------------------------

    def _apply(self, action: Action, flags: dict) -> int:
        """The agent's action: a lane-change request (its direction, 0 for none) or a
        new target speed; an impossible lane change is an IDLE, flagged."""
        sc = self.scenario
        if action in LANE_DIRECTION:
            if self._mask()[action]:
                direction = LANE_DIRECTION[action]
                self._sim.change_lane(direction, sc.episode.decision_interval_s)
                return direction
            flags["invalid_action"] = True
        elif action in (Action.FASTER, Action.SLOWER):
            step = sc.ego.speed_step_mps if action == Action.FASTER else -sc.ego.speed_step_mps
            self.target_speed_mps = float(np.clip(self.target_speed_mps + step, 0.0,
                                                  sc.ego.max_speed_mps))
            self._sim.set_target_speed(self.target_speed_mps)
        return 0

    def _note_lane_change(self, before: EgoState, direction: int, flags: dict) -> None:
        """Flag a lane change that started this decision, and a request SUMO refused."""
        ego = self._ego
        if direction:
            started = _lane_change_started(before, ego, direction)
            flags["lane_change_started"] = started
            flags["refused"] = not started
        elif not self.ego_driver.agent_drives:
            flags["lane_change_started"] = (ego.lane_id != before.lane_id
                                            and ego.road_id == before.road_id)

    def _reward_terms(self, snap: Snapshot, flags: dict) -> dict[str, float]:
        sc, ego = self.scenario, self._ego
        return reward_terms(sc.reward, DecisionOutcome(
            speed_mps=ego.speed_mps, max_speed_mps=sc.ego.max_speed_mps,
            collided=bool(snap.collisions), lane_change_started=flags["lane_change_started"],
            lane_centre_distance_m=abs(ego.lateral_offset_m),
            request_refused=flags["refused"] or flags["invalid_action"],
            leader_gap_m=ego.leader_gap_m))

    def _end_reason(self, snap: Snapshot) -> str | None:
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

    # -- helpers -------------------------------------------------------------

    def warm(self, seeds: list[int] | None = None) -> tuple[int, int]:
        """Build the warmed-up states that episodes with ``seeds`` (default: any
        seed) start from, ahead of time; returns (states needed, states built).

        Leaves SUMO stopped or at a finished warm-up: call ``reset`` next.
        """
        self._done = True
        return self._traffic.pool().warm(self._sim, seeds)

    def _observation_image(self, view: DecisionView) -> np.ndarray:
        return gray(self._image_renderer.render(view.ego, view.snapshot.neighbours))

    def _in_lane_change(self) -> bool:
        return abs(self._ego.lateral_offset_m) > _OFF_CENTRE_M

    def _mask(self) -> np.ndarray:
        if not self.ego_driver.agent_drives:
            mask = np.zeros(len(Action), dtype=np.int8)
            mask[Action.IDLE] = 1
            return mask
        return action_mask(self._ego.lane_index, self._lane_count, self._in_lane_change(),
                           self.target_speed_mps, self.scenario.ego.max_speed_mps)

    def _view(self) -> DecisionView:
        detection = (self.lane_monitor.observe(self.frame(), self._ego)
                     if self.lane_monitor is not None else None)
        return DecisionView(
            snapshot=self._snap, ego=self._ego, target_speed_mps=self.target_speed_mps,
            max_speed_mps=self.scenario.ego.max_speed_mps, lane_count=self._lane_count,
            lane_width_m=self._lane_width_m.get(self._ego.lane_id, 3.2),
            lane_change_in_progress=self._in_lane_change(), frame=self.frame,
            detection=detection)

    @property
    def ego_state(self) -> EgoState | None:
        """The ego's latest state (kept after it has left the road); None before reset."""
        return self._ego

    @property
    def snapshot(self) -> Snapshot | None:
        """What the last decision saw (ego and neighbours); None before reset."""
        return self._snap

    def frame(self) -> np.ndarray:
        """The current full-resolution RGB frame, whatever the render mode (cached)."""
        if self._frame is None:
            self._frame = self.renderer.render(self._ego, self._snap.neighbours)
        return self._frame

    def _info(self, view: DecisionView, flags: dict) -> dict[str, Any]:
        info = {
            "action_mask": self._mask(), "time_s": self._snap.time_s,
            "speed_mps": self._ego.speed_mps, "target_speed_mps": self.target_speed_mps,
            "lane_index": self._ego.lane_index, "sumo_seed": self.sumo_seed, **flags,
        }
        if self.lane_monitor is not None:
            info["lane_detection"] = self.lane_monitor.info()
        return info

    def _kpi_row(self, reason: str) -> dict[str, Any]:
        row: dict[str, Any] = {"scenario": self.scenario.name, "seed": self.sumo_seed}
        row.update(self.kpi.row())
        row.update({
            "reason": reason, "steps": self._steps,
            "sim_time_s": round(self.kpi.elapsed_s, 6), "return": self._return,
            **{f"reward_{k}": v for k, v in self._term_sums.items()},
            "safety": self.scenario.ego.safety if self.ego_driver.agent_drives else "sumo",
            "wall_time_s": time.perf_counter() - self._wall_start,
            "sumo_version": sumo_version(), "lanesim_version": lanesim.__version__,
        })
        if self.lane_monitor is not None:
            row.update(self.lane_monitor.kpi())
        return row

    def video_frame(self) -> np.ndarray:
        """The frame for people: in ``render_options.view`` (``road_up`` by default), with
        the lane-detection overlay when detection is on and the HUD unless turned off."""
        options, ego = self.renderer.options, self._ego
        view_deg = None if options.view == "heading_up" else self.road_frame.heading_deg(ego)
        frame = (self.frame() if view_deg is None
                 else self.renderer.render(ego, self._snap.neighbours, view_deg))
        monitor = self.lane_monitor
        if monitor is not None and monitor.detection is not None:
            def remap(px):  # detection ran on the heading-up frame
                return self.renderer.world_to_pixel(self.renderer.pixel_to_world(px, ego), ego,
                                                    view_deg)
            frame = monitor.overlay(frame, None if view_deg is None else remap,
                                    caption=not options.hud)  # the HUD has its figures
        if not options.hud:
            return frame
        lanes, width_m = max(self._lane_count, 1), self._lane_width_m.get(ego.lane_id, 3.2)
        ppm, half = 1.0 / self.renderer.metres_per_pixel, self.renderer.size_px / 2
        left_m = ego.lateral_offset_m - (lanes - 1 - ego.lane_index + 0.5) * width_m
        right_m = ego.lateral_offset_m + (ego.lane_index + 0.5) * width_m
        hud = HudState(
            speed_mps=ego.speed_mps, target_speed_mps=self.target_speed_mps,
            lane_index=ego.lane_index, lane_count=lanes, action=self._last_action,
            step=self._steps, time_s=self._snap.time_s - self.kpi.start_time_s,
            reward=self._last_reward, episode_return=self._return,
            detection=monitor.summary_line() if monitor is not None else None)
        return draw_hud(frame, hud, (half + left_m * ppm, half + right_m * ppm))

    def render(self):
        if self.render_mode != "rgb_array" or self._snap is None:
            return None
        return self.video_frame()

    def close(self) -> None:
        self._sim.close()
        self._traffic.close()
        self._done = True


def _lane_change_started(before: EgoState, after: EgoState, direction: int) -> bool:
    """Did the ego move sideways towards ``direction`` (+1 left) during the decision?"""
    if after.road_id == before.road_id and after.lane_index != before.lane_index:
        return True
    moved = after.lateral_offset_m - before.lateral_offset_m
    return math.copysign(1.0, moved) == direction and abs(moved) > _OFF_CENTRE_M
