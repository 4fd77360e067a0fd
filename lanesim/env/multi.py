"""Many egos in one SUMO: one simulation step serves every ego.

:class:`ManyEgos` hosts ``[egos] count`` egos ``ego_0 … ego_{N-1}`` in one SUMO.
Each has the single-ego env's observation and action spaces, its own reward
terms, KPI tracker and safety mode (an :class:`~lanesim.env.ego.EgoEpisode`);
SUMO steps once per decision for all of them.

- ``placement = "together"``: the egos start as a group on the route, ``egos.gap_m``
  apart along it, on lanes taken in turn from the start lane. They share the same
  traffic, interact, and can collide with each other (a collision between two egos is
  counted for both).
- ``placement = "spread"``: the egos start spread evenly along the route
  (:attr:`ManyEgos.spacing_m`; at least twice the observation reach plus a margin
  apart), so no ego sees another: nearly independent episodes, for throughput.

An ego whose episode ended can **respawn** (:meth:`ManyEgos.respawn`): SUMO inserts
it afresh in the next step at a free place on the route away from every other ego —
further than its observation reach plus a margin from each, with room ahead and
behind on its lane for the speed it enters at — and its next episode starts there, in
the same warmed-up traffic; SUMO restarts only on :meth:`ManyEgos.reset`, and the
road's traffic flows on for as long as it runs. The
PettingZoo env takes egos whose episode ended off the road (:meth:`ManyEgos.park`);
the vector env respawns them.

With ``[traffic] window`` SUMO keeps only the vehicles in a window around each ego
(:class:`~lanesim.sim.window.TrafficWindow`; overlapping windows are joined, so a
``together`` group has one window around it): the others are ghosts that move on
between the windows, and one that comes into a window is put back into SUMO there.
SUMO's cost then follows the number of egos, not the road's length. A respawned ego's
window is filled from the ghosts at once (none of the other egos sees it happen).
Without a window the whole road is simulated, and SUMO's cost per ego is that of the
road's length ÷ ``count``.
"""

from __future__ import annotations

import math
import time
import weakref

import numpy as np
from gymnasium import spaces

from lanesim.core.errors import LanesimError
from lanesim.core.scenario import WINDOW_MARGIN_M, Scenario, load_scenario
from lanesim.env.actions import Action, EgoDriver
from lanesim.env.ego import EgoEpisode, EgoViews
from lanesim.env.lanesim_env import (
    EGO_DRIVERS,
    SUMO_SEED_RANGE,
    end_simulation,
    lane_widths,
    network_for,
    video_frame,
)
from lanesim.env.placement import FreePlaces, Place
from lanesim.observe.lanes.monitor import LaneMonitor
from lanesim.observe.render import RenderOptions
from lanesim.sim.episode_start import TrafficStart
from lanesim.sim.route import RouteCoordinates
from lanesim.sim.sumo import Simulation, Snapshot
from lanesim.sim.traffic import EGO_TYPE_ID, ego_route
from lanesim.sim.window import GHOST_GAP_M, GHOST_HEADWAY_S, TrafficWindow

#: The warm-up of a group adds the time traffic this fast takes to fill the route.
FILL_SPEED_MPS = 20.0
#: Respawns keep this far from the route's end, beyond an episode's drive.
ARRIVAL_MARGIN_M = 30.0
#: Respawns keep this far past the ego's entry (where SUMO inserts new traffic).
ENTRY_CLEAR_M = 200.0
#: Candidate places tried for a respawn, spread along the route.
RESPAWN_CANDIDATES = 64
def ego_ids(count: int) -> list[str]:
    """The egos' names, ``ego_0 … ego_{count-1}`` (also their SUMO vehicle ids)."""
    return [f"ego_{i}" for i in range(count)]


class ManyEgos:
    """``count`` egos in one SUMO; see the module doc.

    ``scenario``/``overrides``/``backend``/``ego_driver``/``render_options`` as for
    :class:`~lanesim.env.lanesim_env.LanesimEnv`; ``count`` and ``placement``
    override ``[egos]``.
    """

    def __init__(self, scenario: str | Scenario = "highway3/dense", *,
                 count: int | None = None, placement: str | None = None,
                 overrides: dict | None = None, backend: str = "auto",
                 ego_driver: str = "agent", render_options: RenderOptions | None = None) -> None:
        egos = {k: v for k, v in (("count", count), ("placement", placement)) if v is not None}
        overrides = {**(overrides or {})}
        if egos:
            overrides["egos"] = {**overrides.get("egos", {}), **egos}
        if isinstance(scenario, Scenario):
            self.scenario = scenario.replace(**overrides) if overrides else scenario
        else:
            self.scenario = load_scenario(scenario, overrides)
        if ego_driver not in EGO_DRIVERS:
            raise LanesimError("ego_driver", f"unknown ego driver {ego_driver!r}",
                               f"use one of {', '.join(EGO_DRIVERS)}")
        sc = self.scenario
        self.ego_driver = EgoDriver(ego_driver)
        self.network = network_for(sc.network_file)
        self.route = ego_route(sc, self.network)
        self.coords = RouteCoordinates(self.network, self.route)
        self.route_length_m = sum(self.network.edges[e].length_m for e in self.route)
        obs = sc.observation
        self.views = EgoViews(sc, self.network, self.route, render_options)
        self.views.share_with(sc.egos.count)
        self.renderer, self.sensor = self.views.renderer, self.views.sensor
        self.road_frame = self.views.road_frame
        self.ids = ego_ids(sc.egos.count)
        widths = lane_widths(self.network)
        self.episodes = {
            ego: EgoEpisode(ego, sc, self.network, self.route, self.ego_driver,
                            self.views.parts(), self.renderer, widths,
                            LaneMonitor(self.network, self.renderer) if obs.lane_detection
                            else None)
            for ego in self.ids}
        first = self.episodes[self.ids[0]]
        self.observation_space = spaces.Dict({p.key: p.space() for p in first.parts})
        self.action_space = spaces.Discrete(len(Action))
        self._check_fits()
        # The whole road, warmed up until traffic fills it: the scenario's warm-up is
        # meant for the stretch a single ego enters, and after 150 s highway3/dense's
        # traffic reached ~3 km of its 6 (egos further on drove on an empty road).
        self.sim_scenario = sc.replace(traffic={
            "window": {"behind_m": 0.0, "ahead_m": 0.0},
            "warmup_s": sc.traffic.warmup_s + self.route_length_m / FILL_SPEED_MPS})
        self._sim = Simulation(backend=backend)
        self.window = (TrafficWindow(self.network, self.coords, sc.window,
                                     keep_out_m=obs.reach_m + 20.0, ghost_reach_m=math.inf)
                       if sc.window is not None else None)
        # SUMO lives across episodes (respawns): its flows must not run dry.
        self._traffic = TrafficStart(self.sim_scenario, self.network, self.route, None,
                                     eager_insert=self.window is not None, open_ended=True)
        self._parked: set[str] = set()
        self._pending: set[str] = set()
        self.places = FreePlaces(self._sim, self.network, self.route, self.coords,
                                 sc.ego.max_speed_mps)
        self.rng = np.random.default_rng()
        # Dropped without close() (or alive at exit): SUMO still ends, route files go.
        weakref.finalize(self, end_simulation, self._sim, self._traffic)

    # -- set-up -----------------------------------------------------------------

    @property
    def keep_apart_m(self) -> float:
        """How far along the route a respawned ego stays from every other ego."""
        return self.scenario.observation.reach_m + WINDOW_MARGIN_M

    def _first_s(self) -> float:
        first = self.network.edges[self.route[0]]
        return min(self.scenario.ego.depart_pos_m, first.length_m - 1.0)

    def _check_fits(self) -> None:
        """Refuse spread egos the route cannot hold, naming the length they need."""
        sc = self.scenario
        if sc.egos.placement != "spread" or sc.egos.count == 1:
            return
        needed = self._first_s() + sc.egos.count * sc.spread_spacing_m
        window = sc.window
        why = (" (a traffic window each)" if window is not None and sc.egos.spacing_m <= 0
               and sc.spread_spacing_m == window.behind_m + window.ahead_m else "")
        if needed > self.route_length_m:
            raise LanesimError(
                str(sc.source or sc.name),
                f"{sc.egos.count} spread egos {sc.spread_spacing_m:g} m apart{why} need a route "
                f"of {needed:,.0f} m, the route is {self.route_length_m:,.0f} m",
                f"use fewer egos, a smaller egos.spacing_m, or a longer road (e.g. 'lanesim "
                f"net new highway --length-m {int(needed + 1000)}')")

    @property
    def spacing_m(self) -> float:
        """Route distance between neighbouring ``spread`` egos at the start: as set, or
        spread evenly between the entry and an episode's drive before the route's end,
        at least :attr:`Scenario.spread_spacing_m`."""
        sc = self.scenario
        if sc.egos.spacing_m > 0 or sc.egos.count == 1:
            return sc.spread_spacing_m
        usable = self.route_length_m - self._episode_room_m() - self._first_s()
        return max(sc.spread_spacing_m, usable / (sc.egos.count - 1))

    def _episode_room_m(self) -> float:
        """Road an ego should have ahead for a whole episode at top speed: an episode that
        ends by arriving is cut short (and sees the thinner traffic near the end)."""
        sc = self.scenario
        return sc.ego.max_speed_mps * sc.episode.duration_s

    # -- episodes -----------------------------------------------------------------

    def reset(self, seed: int | None = None) -> dict[str, tuple[dict, dict]]:
        """Restart SUMO from the warmed-up traffic of ``seed`` and place every ego; each
        ego's first observation and info."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.sumo_seed = (int(seed) % SUMO_SEED_RANGE if seed is not None
                          else int(self.rng.integers(0, SUMO_SEED_RANGE)))
        wall_start = time.perf_counter()
        sc = self.scenario
        self._traffic.begin(self._sim, self.sumo_seed)
        first = self.network.edges[self.route[0]]
        if sc.ego.start_lane == "random":
            start_lane = int(self.rng.integers(0, first.lane_count))
        else:
            start_lane = min(int(sc.ego.start_lane), first.lane_count - 1)
        self.places.claims, self._pending, self._parked = {}, set(), set()
        starts = []
        for ego, (s, lane) in zip(self.ids, self._start_targets(start_lane), strict=True):
            place = self.places.near(s, lane, skip=ego)
            for other in range(first.lane_count):  # none on its lane: the nearest on any
                found = self.places.near(s, other, skip=ego) if other != lane else None
                if found is not None and (place is None or abs(
                        self._s(found) - s) < abs(self._s(place) - s)):
                    place = found
            if place is None:
                raise LanesimError("egos", f"no free place for {ego} near {s:,.0f} m along "
                                   "the route", "lower the traffic density or the ego "
                                   "count, or change egos.gap_m / egos.spacing_m")
            self.places.claims[ego] = place
            starts.append((ego, self._route_from(place.edge_id), place.lane_index, place.pos_m))
        snaps = self._sim.add_egos(starts, EGO_TYPE_ID, context_range_m=self._context_m)
        self.places.claims = {}
        if self.window is not None:
            self.window.start_many(self._sim, {ego: snaps[ego].ego for ego in self.ids},
                                   self._sim.time_s)
        mode = self.ego_driver.control_mode(sc.ego.safety)
        for ego in self.ids:
            self._sim.set_control(mode, ego)
        return {ego: self.episodes[ego].begin(snaps[ego], self._sim, self.sumo_seed,
                                              self._lane_count(snaps[ego]), wall_start)
                for ego in self.ids}

    @property
    def _context_m(self) -> float:
        return max(self.scenario.observation.reach_m, 100.0)

    def _s(self, place: Place) -> float:
        return self.coords.s(place.edge_id, place.pos_m)

    def _route_from(self, edge_id: str) -> tuple[str, ...]:
        """The ego route from ``edge_id`` on (an ego enters SUMO on its route's first edge)."""
        return self.route[self.route.index(edge_id):]

    def _start_targets(self, start_lane: int) -> list[tuple[float, int]]:
        """(route position, lane) each ego is meant to start at."""
        sc = self.scenario
        lanes = self.network.edges[self.route[0]].lane_count
        entry = self._first_s()
        if sc.egos.placement == "spread":  # each ego its own lane, as a lone ego would
            lanes_at = [self._lanes_at(entry + i * self.spacing_m)
                        for i in range(sc.egos.count)]
            return [(entry + i * self.spacing_m,
                     int(self.rng.integers(0, len(lanes_at[i])))
                     if sc.ego.start_lane == "random" else min(start_lane, len(lanes_at[i]) - 1))
                    for i in range(sc.egos.count)]
        # together: one behind the other, ``gap_m`` apart, on lanes taken in turn
        return [(entry + i * sc.egos.gap_m, (start_lane + i) % lanes)
                for i in range(sc.egos.count)]

    @property
    def live(self) -> list[str]:
        """The egos whose episode is running, in ego order."""
        return [ego for ego in self.ids if not self.episodes[ego].done]

    def step(self, actions: dict[str, int]) -> dict[str, tuple]:
        """One decision for every live ego, one SUMO step for all of them.

        ``actions`` maps each live ego to its action. Returns per live ego ``(obs,
        reward, terminated, truncated, info)``, and per ego :meth:`respawn` asked for
        whose new vehicle SUMO inserted in this step, its new episode's first ``(obs,
        0.0, False, False, info)`` with ``info["respawned"]``. (One SUMO could not
        insert yet is placed again and comes in a later step.) An ego whose episode
        ended is done until :meth:`respawn` or :meth:`reset`.
        """
        sc = self.scenario
        live = self.live
        missing = [ego for ego in live if ego not in actions]
        if missing:
            raise LanesimError("actions", f"no action for {', '.join(missing)}",
                               "give an action for every live ego")
        sent = {ego: self.episodes[ego].apply(actions[ego], self._sim) for ego in live}
        snaps = self._sim.advance_egos(sc.steps_per_decision, tuple(live))
        self.places.claims = {}
        pairs = [(snaps[ego].ego, snaps[ego].neighbours) for ego in live
                 if snaps[ego].ego is not None]
        if sc.observation.sensor:  # every ego's rays in one pass (read back per ego)
            self.sensor.prefetch(pairs)
        if self.views.image_renderer is not None:  # every image's vehicles placed at once
            self.views.image_renderer.prefetch(pairs)
        results = {ego: self.episodes[ego].finish(snaps[ego], *sent[ego]) for ego in live}
        mode = self.ego_driver.control_mode(sc.ego.safety)
        for ego in sorted(self._pending):
            if not self._sim.ego_departed(ego):
                self.respawn(ego)  # SUMO found no room there after all: another place
                continue
            self._pending.discard(ego)
            self._sim.set_control(mode, ego)
            snap = self._sim.watch_ego(ego, self._context_m)
            obs, info = self.episodes[ego].begin(snap, self._sim, self.sumo_seed,
                                                 self._lane_count(snap))
            info["respawned"] = True
            results[ego] = (obs, 0.0, False, False, info)
        if self.window is not None:
            on_road = {ego: self.episodes[ego].ego for ego in self.live
                       if self.episodes[ego].ego is not None}
            self.window.maintain_many(on_road, self._sim.time_s)
        return results

    def park(self, ego: str) -> None:
        """Take a done ego off the road for the rest of the simulation."""
        self._sim.remove_ego(ego)
        self._parked.add(ego)
        if self.window is not None:
            self.window.drop(ego)

    def respawn(self, ego: str) -> None:
        """Start a done ego's next episode: SUMO inserts it in the next step at the free
        place on the route furthest from the other egos (at least :attr:`keep_apart_m`
        from each); that step's result for it is the new episode's first observation."""
        if not self.episodes[ego].done:
            raise LanesimError(ego, "respawn of an ego whose episode is running",
                               "respawn only egos whose episode ended")
        place = self._respawn_place(ego)
        if place is None:
            raise LanesimError("egos", f"no free place on the route to respawn {ego}",
                               "use fewer egos or a longer road")
        self._sim.respawn_ego(ego, self._route_from(place.edge_id), EGO_TYPE_ID,
                              place.lane_index, place.pos_m)
        if self.window is not None:
            speed = self.scenario.ego.max_speed_mps
            self.window.open(ego, self._s(place), place.lane_index,
                             GHOST_GAP_M + GHOST_HEADWAY_S * speed, self._sim.time_s)
        self.places.claims[ego] = place
        self._pending.add(ego)
        self._parked.discard(ego)

    @property
    def pending(self) -> frozenset[str]:
        """Egos SUMO is to insert in the next step (asked to respawn)."""
        return frozenset(self._pending)

    def _ego_positions(self, skip: str) -> list[float]:
        positions = []
        for other in self.ids:
            if other == skip:
                continue
            if other in self.places.claims:
                claim = self.places.claims[other]
                positions.append(self.coords.s(claim.edge_id, claim.pos_m))
                continue
            state = self.episodes[other].ego
            if state is None:
                continue
            s = self.coords.s(state.road_id, state.lane_pos_m)
            if s is not None:
                positions.append(s)
        return positions

    def _respawn_place(self, ego: str) -> Place | None:
        """The free place furthest from the other egos (at least :attr:`keep_apart_m`),
        among those with an episode's drive ahead first, then anywhere on the route."""
        others = self._ego_positions(ego)
        low = self._first_s() + ENTRY_CLEAR_M  # not where SUMO inserts new traffic
        end = max(self.route_length_m - ARRIVAL_MARGIN_M - ENTRY_CLEAR_M, low + 1.0)
        room_end = self.route_length_m - self._episode_room_m() - ARRIVAL_MARGIN_M
        candidates = np.linspace(low, end, RESPAWN_CANDIDATES)
        distance = np.array([min((abs(c - o) for o in others), default=np.inf)
                             for c in candidates])
        order = sorted(range(len(candidates)),
                       key=lambda k: (candidates[k] > room_end, -distance[k]))
        for k in order:
            if distance[k] < self.keep_apart_m:
                continue
            lanes = self._lanes_at(float(candidates[k]))
            for lane in self.rng.permutation(lanes):
                place = self.places.near(float(candidates[k]), int(lane), skip=ego,
                                              search_m=100.0)
                if place is not None and self.coords.s(place.edge_id, place.pos_m) < low:
                    place = None
                if place is not None:
                    return place
        return None

    def _lanes_at(self, s: float) -> list[int]:
        edge, _ = self._edge_at(s)
        return list(range(self.network.edges[edge].lane_count))

    def _edge_at(self, s: float) -> tuple[str, float]:
        """The route edge at route position ``s`` and the position along it."""
        for edge_id in self.route:
            start = self.coords.start_m[edge_id]
            length = self.network.edges[edge_id].length_m
            if s < start + length:
                return edge_id, max(0.0, s - start)
        last = self.route[-1]
        return last, self.network.edges[last].length_m - 1.0

    def _lane_count(self, snap: Snapshot) -> int:
        if snap.ego is not None and snap.ego.road_id in self.network.edges:
            return self.network.edges[snap.ego.road_id].lane_count
        return self.network.edges[self.route[0]].lane_count

    def warm(self, seeds: list[int] | None = None) -> tuple[int, int]:
        """Build the warmed-up states (of the whole road) that episodes with ``seeds``
        start from, ahead of time; returns (states needed, states built)."""
        for episode in self.episodes.values():
            episode.done = True
        return self._traffic.pool().warm(self._sim, seeds)

    def min_gap_m(self) -> float:
        """The smallest distance between two live egos' centres now (inf with fewer)."""
        centres = np.array([self.episodes[ego].ego.centre_m for ego in self.live])
        if len(centres) < 2:
            return np.inf
        d = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
        return float(d[np.triu_indices(len(centres), 1)].min())

    # -- pictures and the end ---------------------------------------------------------

    def frames(self) -> list[np.ndarray]:
        """Every live ego's video frame (HUD included), in ego order."""
        return [video_frame(self.episodes[ego], self.renderer, self.road_frame)
                for ego in self.live]

    def group_frame(self) -> np.ndarray:
        """The egos' video frames side by side, in rows of at most four."""
        frames = self.frames()
        size = frames[0].shape
        per_row = min(4, len(frames))
        rows = []
        for k in range(0, len(frames), per_row):
            row = frames[k:k + per_row]
            row += [np.zeros(size, np.uint8)] * (per_row - len(row))
            rows.append(np.concatenate(row, axis=1))
        return np.concatenate(rows, axis=0)

    def close(self) -> None:
        end_simulation(self._sim, self._traffic)
        for episode in self.episodes.values():
            episode.done = True
