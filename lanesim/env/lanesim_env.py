"""The single-ego Gymnasium environment, :class:`LanesimEnv` (its docstring is the spec).

Registered as ``lanesim/Highway-v0`` and friends; one ego per SUMO (for many egos of
one SUMO see :mod:`lanesim.env.multi`).
"""

from __future__ import annotations

import time
import weakref
from functools import lru_cache
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lanesim.core.errors import LanesimError
from lanesim.core.scenario import Scenario, load_scenario
from lanesim.env.actions import Action, EgoDriver
from lanesim.env.ego import EgoEpisode, EgoViews
from lanesim.observe.highway_types import RoadFrame
from lanesim.observe.hud import HudState, draw_hud
from lanesim.observe.lanes.monitor import LaneMonitor
from lanesim.observe.render import BirdsEyeRenderer, RenderOptions
from lanesim.sim.episode_start import TrafficStart
from lanesim.sim.network import RoadNetwork
from lanesim.sim.route import RouteCoordinates
from lanesim.sim.sumo import EgoState, Simulation, Snapshot
from lanesim.sim.traffic import EGO_TYPE_ID, ego_route
from lanesim.sim.window import TrafficWindow

EGO_ID = "ego"
SUMO_SEED_RANGE = 2**31 - 1
EGO_DRIVERS = tuple(EgoDriver)


@lru_cache(maxsize=8)
def network_for(path: Path) -> RoadNetwork:
    """The parsed network of a ``.net.xml`` (parsing takes a while; envs of a process
    share it)."""
    return RoadNetwork(path)


def lane_widths(network: RoadNetwork) -> dict[str, float]:
    """Every lane's width by lane id, internal (junction) lanes included."""
    widths = {lane.id: lane.width_m for e in network.edges.values() for lane in e.lanes}
    widths.update({lane.id: lane.width_m for lane in network.internal_lanes})
    return widths


class LanesimEnv(gym.Env):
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

    **Many egos** — this env drives one ego and refuses ``[egos] count`` > 1; a group of
    egos in one SUMO is :mod:`lanesim.env.parallel` (PettingZoo) or, through the
    registered ``vector_entry_point``, ``gymnasium.make_vec(id, num_envs=K)``
    (:mod:`lanesim.env.vector`).

    **Version history** — v0: first release.
    """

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
        if sc.egos.count > 1:
            raise LanesimError(str(sc.source or sc.name),
                               f"[egos] count = {sc.egos.count}: this env drives one ego",
                               "use lanesim.env.parallel.parallel_env (PettingZoo) or "
                               "gymnasium.make_vec(..., num_envs=N) for many egos")
        self.render_mode = render_mode
        self.ego_driver = EgoDriver(ego_driver)
        self.metadata = {**self.metadata,
                         "render_fps": round(1.0 / sc.episode.decision_interval_s)}
        self.network = network_for(sc.network_file)
        self.route = ego_route(sc, self.network)
        obs = sc.observation
        self.views = EgoViews(sc, self.network, self.route, render_options)
        self.renderer, self._image_renderer = self.views.renderer, self.views.image_renderer
        self.lane_monitor = (LaneMonitor(self.network, self.renderer) if obs.lane_detection
                             else None)
        self.sensor, self.road_frame = self.views.sensor, self.views.road_frame
        parts = self.views.parts()
        self.observation_space = spaces.Dict({p.key: p.space() for p in parts})
        self.action_space = spaces.Discrete(len(Action))
        self._episode = EgoEpisode(EGO_ID, sc, self.network, self.route, self.ego_driver,
                                   parts, self.renderer, lane_widths(self.network),
                                   self.lane_monitor)
        self._sim = Simulation(backend=backend, gui=gui)
        self._window = (TrafficWindow(self.network, RouteCoordinates(self.network, self.route),
                                      sc.window, keep_out_m=obs.reach_m + 20.0)
                        if sc.window is not None else None)
        self._traffic = TrafficStart(sc, self.network, self.route, self._window)
        # close() is the contract; an env dropped without it (or alive at exit) still
        # ends its SUMO child and removes its route files (weakref.finalize, not __del__).
        weakref.finalize(self, end_simulation, self._sim, self._traffic)

    # -- episode -------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sc = self.scenario
        # SUMO's --seed is a 32-bit int: larger seeds are folded into its range.
        self.sumo_seed = int(seed) % SUMO_SEED_RANGE if seed is not None else int(
            self.np_random.integers(0, SUMO_SEED_RANGE))
        wall_start = time.perf_counter()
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
        if self.renderer.options.augment.per_frame:  # only then: default runs draw as before
            self.renderer.reseed(int(self.np_random.integers(0, 2**32)))
            if self._image_renderer is not None:
                self._image_renderer.reseed(int(self.np_random.integers(0, 2**32)))
        return self._episode.begin(snap, self._sim, self.sumo_seed, first_edge.lane_count,
                                   wall_start)

    def step(self, action):
        episode = self._episode
        direction, flags = episode.apply(action, self._sim)
        snap = self._sim.advance(self.scenario.steps_per_decision)
        if self._window is not None and snap.ego is not None:
            self._window.maintain(snap.ego, snap.time_s)
        return episode.finish(snap, direction, flags)

    # -- helpers -------------------------------------------------------------

    def warm(self, seeds: list[int] | None = None) -> tuple[int, int]:
        """Build the warmed-up states that episodes with ``seeds`` (default: any
        seed) start from, ahead of time; returns (states needed, states built).

        Leaves SUMO stopped or at a finished warm-up: call ``reset`` next.
        """
        self._episode.done = True
        return self._traffic.pool().warm(self._sim, seeds)

    @property
    def _ego(self) -> EgoState | None:
        return self._episode.ego

    @property
    def kpi(self):
        """The current episode's KPI tracker (:class:`~lanesim.env.kpi.KpiTracker`)."""
        return self._episode.kpi

    @property
    def target_speed_mps(self) -> float:
        return self._episode.target_speed_mps

    @property
    def ego_state(self) -> EgoState | None:
        """The ego's latest state (kept after it has left the road); None before reset."""
        return self._episode.ego

    @property
    def snapshot(self) -> Snapshot | None:
        """What the last decision saw (ego and neighbours); None before reset."""
        return self._episode.snap

    def frame(self) -> np.ndarray:
        """The current full-resolution RGB frame, whatever the render mode (cached)."""
        return self._episode.frame()

    def video_frame(self) -> np.ndarray:
        """The frame for people: in ``render_options.view`` (``road_up`` by default), with
        the lane-detection overlay when detection is on and the HUD unless turned off."""
        return video_frame(self._episode, self.renderer, self.road_frame)

    def render(self):
        if self.render_mode != "rgb_array" or self._episode.snap is None:
            return None
        return self.video_frame()

    def close(self) -> None:
        end_simulation(self._sim, self._traffic)
        self._episode.done = True


def end_simulation(sim: Simulation, traffic: TrafficStart) -> None:
    """End SUMO (the TraCI process or libsumo's simulation) and remove the route files;
    doing it again does nothing."""
    sim.close()
    traffic.close()


def video_frame(episode: EgoEpisode, renderer: BirdsEyeRenderer, road_frame: RoadFrame
                ) -> np.ndarray:
    """An ego's frame for people: ``renderer.options.view`` (``road_up`` by default),
    the lane-detection overlay when detection is on, the HUD unless turned off."""
    options, ego, snap = renderer.options, episode.ego, episode.snap
    view_deg = None if options.view == "heading_up" else road_frame.heading_deg(ego)
    frame = (episode.frame() if view_deg is None
             else renderer.render(ego, snap.neighbours, view_deg))
    monitor = episode.lane_monitor
    if monitor is not None and monitor.detection is not None:
        def remap(px):  # detection ran on the heading-up frame
            return renderer.world_to_pixel(renderer.pixel_to_world(px, ego), ego, view_deg)
        frame = monitor.overlay(frame, None if view_deg is None else remap,
                                caption=not options.hud)  # the HUD has its figures
    if not options.hud:
        return frame
    lanes = max(episode.lane_count, 1)
    width_m = episode.lane_width_m.get(ego.lane_id, 3.2)
    ppm, half = 1.0 / renderer.metres_per_pixel, renderer.size_px / 2
    left_m = ego.lateral_offset_m - (lanes - 1 - ego.lane_index + 0.5) * width_m
    right_m = ego.lateral_offset_m + (ego.lane_index + 0.5) * width_m
    hud = HudState(
        speed_mps=ego.speed_mps, target_speed_mps=episode.target_speed_mps,
        lane_index=ego.lane_index, lane_count=lanes, action=episode.last_action,
        step=episode.steps, time_s=snap.time_s - episode.kpi.start_time_s,
        reward=episode.last_reward, episode_return=episode.episode_return,
        detection=monitor.summary_line() if monitor is not None else None)
    return draw_hud(frame, hud, (half + left_m * ppm, half + right_m * ppm))
