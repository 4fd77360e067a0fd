"""The ego-centred traffic window: SUMO simulates only the ego's surroundings.

With ``[traffic] window = { behind_m, ahead_m }`` the episode starts from the
whole road's warmed-up traffic as usual, and then SUMO keeps only the vehicles
between ``behind_m`` behind and ``ahead_m`` ahead of the ego, measured along
the ego's route. (With warm-state resets the saved state already holds only
the window around the ego's start, plus ``TRIM_MARGIN_M``: :meth:`TrafficWindow.trim`
takes the rest out before it is saved, and they start the episode as ghosts.)
A vehicle that leaves that stretch is not forgotten: it is
taken out of SUMO and becomes a *ghost* that goes on at the speed it had, along
its own route (a ghost on an on-ramp goes on along the ramp). A ghost whose
position comes back inside the window — the ego caught up with a slower one
ahead, or a faster one behind caught up with the ego — is put back into SUMO
there, with its own type, lane, speed and speed factor. The traffic SUMO
simulates therefore starts as the full road's and keeps being fed by the very
vehicles that would have crossed the window's edges, the road's own new
arrivals included (they start as ghosts at their entry), while the cost
follows the ego's surroundings instead of the road's length.

Two approximations, checked by the fidelity guard (:mod:`lanesim.experiments.fidelity`)
against the whole road. Outside the window a ghost on the ego's road drifts, with a time constant of
``GHOST_RELAX_S``, to the mean speed SUMO's vehicles drive in its lane inside
the window (it never drives through a slower ghost ahead in its lane: it
falls in behind it). A ghost that kept the speed it left with instead froze
one moment of stop-and-go traffic for the rest of the episode: slow ghosts
ahead that the ego later caught up with added 12 % to the vehicles a
``keep_lane`` ego overtakes (README, fidelity guard). And a vehicle near the
front edge has lost its real leader, so within ``FRONT_HOLD_M`` of the edge it
follows the nearest ghost ahead in its lane (held to that ghost's speed while it
is close) instead of speeding away. Vehicles are put back only at least the
observation's reach + 20 m from the ego (the scenario refuses a window closer
than the sensor range + 100 m), so none appears in view. SUMO inserts a
returning vehicle only where it fits; one that does not fit stays a ghost and
tries again at the next upkeep a safe gap further on, as a vehicle queued behind
the window's edge would.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from lanesim.core.scenario import WindowConfig
from lanesim.sim.ghosts import Ghosts, nearest_span, runs
from lanesim.sim.network import RoadNetwork
from lanesim.sim.route import RouteCoordinates
from lanesim.sim.sumo import EgoState, Simulation
from lanesim.sim.sumo.vehicles import BackgroundVehicles
from lanesim.sim.warm_states import WarmGhosts

#: Vehicles this close to the window's front follow the ghosts ahead of them.
FRONT_HOLD_M = 150.0
#: Ghosts further than this outside the window are dropped: they cannot come back
#: within any episode (the relative speeds of traffic are tens of m/s at most).
GHOST_REACH_M = 3000.0
#: The gap a ghost keeps to the ghost ahead in its lane: standstill gap + headway.
GHOST_GAP_M, GHOST_HEADWAY_S = 7.5, 1.0
#: A vehicle near the front follows a ghost ahead closer than gap + this × its speed.
FOLLOW_HEADWAY_S = 3.0
#: Time constant (s) of a ghost's drift to its lane's mean speed in the window:
#: 10 s overshot (the traffic around a keep_lane ego 5 % thinner), keeping the
#: speed (no drift) gave 12 % more overtakes; 30 s passes the fidelity guard.
GHOST_RELAX_S = 30.0
#: Lane keys are ``group * LANE_KEY_GROUP + lane index``; group 0 is the ego's road.
LANE_KEY_GROUP = 64
#: A warmed-up state trimmed for the window keeps this much more road on each
#: side than the window (the ego enters a step or more later; the first upkeep
#: takes out what has left by then).
TRIM_MARGIN_M = 50.0


@dataclass(frozen=True)
class _Route:
    edges: tuple[str, ...]
    starts_m: np.ndarray  # each edge's start along this route
    length_m: float
    s0_m: np.ndarray  # ego-route position of each edge's start (NaN: none)
    lanes: np.ndarray  # lane count of each edge
    on_ego_route: np.ndarray  # is each edge one of the ego route's
    edge_key: np.ndarray  # a number per edge id, shared by every route through it


class TrafficWindow:
    """Keeps SUMO's traffic to the window around the ego for one episode."""

    def __init__(self, network: RoadNetwork, coords: RouteCoordinates, config: WindowConfig,
                 keep_out_m: float, ghost_reach_m: float = GHOST_REACH_M) -> None:
        """``ghost_reach_m``: ghosts further than this outside every window are dropped
        (inf keeps every ghost until it leaves the network: with egos that respawn
        anywhere on the road, a window can open anywhere)."""
        self.ghost_reach_m = ghost_reach_m
        self.network = network
        self.coords = coords
        self.behind_m, self.ahead_m = config.behind_m, config.ahead_m
        self.upkeep_s = config.upkeep_s  # how often (simulated s) vehicles go out and back
        self.keep_out_m = keep_out_m  # never put a vehicle back closer than this to the ego
        self._route_index: dict[tuple[str, ...], int] = {}
        self._route_list: list[_Route] = []
        self._edge_keys: dict[str, int] = {}

    def trim_recipe(self, centre_s: float) -> dict:
        """What decides which vehicles :meth:`trim` takes out (for the state cache's key)."""
        return {"behind_m": self.behind_m, "ahead_m": self.ahead_m, "centre_m": centre_s,
                "margin_m": TRIM_MARGIN_M, "route": sorted(self.coords.route_edges)}

    def trim(self, sim: Simulation, centre_s: float) -> list[list]:
        """Take the vehicles the window would not keep around an ego at ``centre_s``
        (along its route) out of a warmed-up simulation that has no ego yet; return
        them as ghost rows: [edges of their route, position along it, speed, lane,
        speed factor, type]. :meth:`start` takes them back as ghosts."""
        vehicles = BackgroundVehicles(sim, ())
        rear = centre_s - self.behind_m - TRIM_MARGIN_M
        front = centre_s + self.ahead_m + TRIM_MARGIN_M
        rows = []
        for vid, state in vehicles.states(vehicles.ids()).items():
            s = self.coords.s(state.road_id, state.lane_pos_m)
            if s is None or rear <= s <= front:
                continue  # kept (one off the ego's roads goes at the first upkeep)
            details = vehicles.details(vid)
            r = self._route(details.route)
            pos = float(self._route_list[r].starts_m[details.route_index]) + state.lane_pos_m
            rows.append([list(details.route), pos, state.speed_mps, state.lane_index,
                         details.speed_factor, details.type_id])
            vehicles.remove(vid)
        return rows

    def start(self, sim: Simulation, ego_id: str, ego: EgoState, time_s: float,
              ghosts: WarmGhosts | None = None) -> None:
        """A new episode: take everything outside the window out of SUMO; ``ghosts``
        are the vehicles a trimmed warm state left out (:meth:`trim`)."""
        self.start_many(sim, {ego_id: ego}, time_s, ghosts)

    def start_many(self, sim: Simulation, egos: dict[str, EgoState], time_s: float,
                   ghosts: WarmGhosts | None = None) -> None:
        """:meth:`start` for several egos: a window around each (where windows overlap,
        their union), the vehicles outside every window ghosts."""
        self._vehicles = BackgroundVehicles(sim, tuple(egos))
        self._ghosts = Ghosts()
        if ghosts is not None and ghosts.rows:
            dt = time_s - ghosts.time_s
            rows = [(self._route(tuple(edges)), pos + speed * dt, speed, lane, factor, type_id)
                    for edges, pos, speed, lane, factor, type_id in ghosts.rows]
            self._ghosts.extend(rows, {row[5]: self._vehicles.type_max_speed(row[5])
                                       for row in rows})
        self._pending: dict[str, tuple] = {}
        self._held: set[str] = set()  # vehicles following a ghost
        self._count = 0
        self._last_s = self._ghosts_s = time_s
        self._next_s = time_s
        self._ego_s = {ego_id: self.coords.s(ego.road_id, ego.lane_pos_m) or 0.0
                       for ego_id, ego in egos.items()}
        self.inserted = self.refused = self.displaced = 0
        self.maintain_many(egos, time_s)

    def maintain(self, ego: EgoState, time_s: float) -> None:
        """Every ``upkeep_s`` of simulated time: move vehicles out of and into SUMO."""
        if time_s + 1e-9 < self._next_s:
            return
        (ego_id,) = self._ego_s
        self.maintain_many({ego_id: ego}, time_s)

    def maintain_many(self, egos: dict[str, EgoState], time_s: float) -> None:
        """:meth:`maintain` for the egos of :meth:`start_many` still on the road (an ego
        left out is taken off: :meth:`drop`)."""
        if time_s + 1e-9 < self._next_s:
            return
        dt = time_s - self._last_s
        for ego_id, ego in egos.items():
            ego_s = self.coords.s(ego.road_id, ego.lane_pos_m)
            self._ego_s[ego_id] = (ego_s if ego_s is not None
                                   else self._ego_s[ego_id] + ego.speed_mps * dt)
        rears, fronts = self._spans()
        self._last_s, self._next_s = time_s, time_s + self.upkeep_s
        vehicles, ghosts = self._vehicles, self._ghosts
        on_road = vehicles.ids()
        present = set(on_road)
        self._advance_ghosts(time_s)
        leaving = []
        waiting = vehicles.waiting() if self._pending else set()
        # A vehicle put back last time is on the road, still waiting to enter, or
        # (neither) has entered and left the network already.
        for vid, (r, pos, speed, lane, factor, type_id) in self._pending.items():
            if vid not in present and vid in waiting:
                # SUMO found no room: a vehicle took its place (one that came up behind
                # it in the gap, say). It goes on as a ghost a safe gap further ahead.
                vehicles.remove(vid)
                ahead_m = speed * dt + GHOST_GAP_M + GHOST_HEADWAY_S * speed
                leaving.append((r, pos + ahead_m, speed, lane, factor, type_id))
                self.refused += 1
        self._pending.clear()
        near_front = []
        # The ego road's lanes in each window: (window, lane) -> speeds
        lane_speeds: dict[tuple[int, int], list[float]] = {}
        start_m, route_edges, held = self.coords.start_m, self.coords.route_edges, self._held
        for vid, state in vehicles.states(on_road).items():
            start = start_m.get(state.road_id)  # the route position: RouteCoordinates.s
            if start is None:
                if not state.road_id.startswith(":"):  # a road the ego's traffic never meets
                    vehicles.remove(vid)
                continue  # inside a junction: placed at the next look
            s = start + state.lane_pos_m
            w = bisect.bisect_right(rears, s) - 1
            if w >= 0 and s <= fronts[w]:
                if state.road_id in route_edges:
                    lane_speeds.setdefault((w, state.lane_index), []).append(state.speed_mps)
                if s > fronts[w] - FRONT_HOLD_M:
                    near_front.append((vid, s, self._lane_key(state.road_id, state.lane_index),
                                       state.speed_mps))
                elif vid in held:
                    vehicles.hold_speed(vid, None)
                    held.discard(vid)
                continue
            details = vehicles.details(vid)
            r = self._route(details.route)
            pos = float(self._route_list[r].starts_m[details.route_index]) + state.lane_pos_m
            leaving.append((r, pos, state.speed_mps, state.lane_index, details.speed_factor,
                            details.type_id))
            self._held.discard(vid)
            vehicles.remove(vid)
        ghosts.extend(leaving, {x[5]: vehicles.type_max_speed(x[5]) for x in leaving})
        s, edge, key = self._locate_ghosts()
        nearest, _ = nearest_span(s, rears, fronts)
        self._relax_ghosts(key, nearest,
                           {k: float(np.mean(v)) for k, v in lane_speeds.items()}, dt)
        self._queue_ghosts(s, key)  # moves ghosts (and s) back behind the ghost ahead
        self._follow_ghosts(near_front, s, key)
        _, distance = nearest_span(s, rears, fronts)
        with np.errstate(invalid="ignore"):
            reachable = distance <= self.ghost_reach_m
            inside = distance == 0.0
        # A ghost inside but within view of an ego is dropped: in the whole road it
        # would be there already, so that is the lesser error (it hardly happens).
        back = inside & self._out_of_view(s)
        for i in np.flatnonzero(back):
            self._put_back(ghosts.row(i), int(edge[i]))
        ghosts.keep(reachable & ~inside)

    def _advance_ghosts(self, time_s: float) -> None:
        """Move the ghosts on to where they are at ``time_s``."""
        self._ghosts.pos_m += self._ghosts.speed_mps * (time_s - self._ghosts_s)
        self._ghosts_s = time_s

    def open(self, ego_id: str, centre_s: float, lane_index: int, half_gap_m: float,
             time_s: float) -> None:
        """A window for an ego about to enter at ``centre_s`` along the route (a respawn
        in :class:`~lanesim.env.multi.ManyEgos`): the ghosts in it are put back now, in
        view of the new ego too (its episode has not begun) but not of the others; a
        ghost within ``half_gap_m`` of the ego's place on its lane is dropped."""
        self._ego_s[ego_id] = centre_s
        self._vehicles.add_ego(ego_id)
        self._advance_ghosts(time_s)
        rears, fronts = self._spans()
        s, edge, key = self._locate_ghosts()
        _, distance = nearest_span(s, rears, fronts)
        with np.errstate(invalid="ignore"):
            mine = (s >= centre_s - self.behind_m) & (s <= centre_s + self.ahead_m)
            clash = mine & (key == lane_index) & (np.abs(s - centre_s) < half_gap_m)
        others = self._out_of_view(s, skip=ego_id)
        for i in np.flatnonzero(mine & ~clash & others):
            self._put_back(self._ghosts.row(i), int(edge[i]))
        self.displaced += int(clash.sum())
        with np.errstate(invalid="ignore"):
            self._ghosts.keep((distance <= self.ghost_reach_m) & ~mine)

    def drop(self, ego_id: str) -> None:
        """Take an ego's window away (it left the road); its vehicles become ghosts at
        the next upkeep."""
        self._ego_s.pop(ego_id, None)
        self._vehicles.remove_ego(ego_id)

    def _spans(self) -> tuple[list[float], list[float]]:
        """The windows' [rear, front] along the route, overlapping ones joined, in order."""
        spans = sorted((s - self.behind_m, s + self.ahead_m) for s in self._ego_s.values())
        rears: list[float] = []
        fronts: list[float] = []
        for rear, front in spans:
            if fronts and rear <= fronts[-1]:
                fronts[-1] = max(fronts[-1], front)
            else:
                rears.append(rear)
                fronts.append(front)
        return rears, fronts

    def _out_of_view(self, s: np.ndarray, skip: str | None = None) -> np.ndarray:
        """Which route positions are at least ``keep_out_m`` from every ego (but ``skip``)."""
        ok = np.ones(len(s), bool)
        for ego_id, ego_s in self._ego_s.items():
            if ego_id != skip:
                with np.errstate(invalid="ignore"):
                    ok &= np.abs(s - ego_s) >= self.keep_out_m
        return ok

    def _lane_key(self, road_id: str, lane_index: int) -> int:
        """One number per lane: the ego route's lanes by index, others per edge."""
        group = 0 if road_id in self.coords.route_edges else self._edge_keys.setdefault(
            road_id, len(self._edge_keys) + 1)
        return group * LANE_KEY_GROUP + lane_index

    def _locate_ghosts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each ghost's place along the ego's route (NaN once it has left the
        network), the index of its edge on its own route, and its lane key."""
        g = self._ghosts
        s = np.full(len(g), np.nan)
        edge = np.zeros(len(g), int)
        group = np.zeros(len(g), int)
        one_route = len(g) and g.route.min() == g.route.max()  # the usual case: no masks
        for r in (g.route[:1] if one_route else np.unique(g.route)):
            route = self._route_list[r]
            mine = slice(None) if one_route else g.route == r
            pos = g.pos_m[mine]
            k = np.searchsorted(route.starts_m, pos, side="right") - 1
            s[mine] = np.where(pos >= route.length_m, np.nan,
                               route.s0_m[k] + pos - route.starts_m[k])
            edge[mine] = k
            group[mine] = np.where(route.on_ego_route[k], 0, route.edge_key[k])
        return s, edge, group * LANE_KEY_GROUP + g.lane

    def _follow_ghosts(self, near_front: list, s: np.ndarray, key: np.ndarray) -> None:
        """Vehicles near the window's front follow the ghost ahead in their lane.

        In the whole road their leader would be there; without it they would
        speed away and leave through the front. Held at the ghost's speed while
        it is close ahead, handed back to SUMO once it is not.
        """
        if not near_front:
            return
        vehicles = self._vehicles
        ok = ~np.isnan(s)
        # Ghosts sorted by lane key, then position: each vehicle's leader is the
        # first ghost after it in its own key's run.
        idx = np.flatnonzero(ok)
        order = idx[np.lexsort((s[idx], key[idx]))]
        ks, ss = key[order], s[order]
        for vid, vs, vkey, speed in near_front:
            lo = np.searchsorted(ks, vkey, side="left")
            hi = np.searchsorted(ks, vkey, side="right")
            j = lo + np.searchsorted(ss[lo:hi], vs, side="right")
            gap = ss[j] - vs if j < hi else math.inf
            if gap < GHOST_GAP_M + FOLLOW_HEADWAY_S * speed:
                # Its speed, less what closes a gap shorter than a safe one in 2 s.
                short = max(0.0, GHOST_GAP_M + GHOST_HEADWAY_S * speed - gap)
                target = max(0.0, float(self._ghosts.speed_mps[order[j]]) - short / 2.0)
                vehicles.hold_speed(vid, target)
                self._held.add(vid)
            elif vid in self._held:
                vehicles.hold_speed(vid, None)
                self._held.discard(vid)

    def _relax_ghosts(self, key: np.ndarray, window: np.ndarray,
                      flow: dict[tuple[int, int], float], dt: float) -> None:
        """Ghosts on the ego road's lanes drift to the mean speed SUMO's vehicles
        drive in their lane in the nearest window (``window``: its index per ghost;
        capped by their type's top speed); ghosts elsewhere (an on-ramp, a lane no
        vehicle in that window is in) keep theirs."""
        g = self._ghosts
        windows = 1 + max((w for w, _ in flow), default=0)
        by_lane = np.full((windows, LANE_KEY_GROUP), np.nan)
        for (w, lane), speed in flow.items():
            by_lane[w, lane] = speed
        on_road = (key < LANE_KEY_GROUP) & (window < windows)
        target = np.where(on_road, by_lane[np.where(on_road, window, 0),
                                           np.where(on_road, key, 0)], np.nan)
        target = np.minimum(target, g.top_mps)
        ok = ~np.isnan(target)
        rate = min(1.0, dt / GHOST_RELAX_S)
        g.speed_mps[ok] += (target[ok] - g.speed_mps[ok]) * rate

    def _queue_ghosts(self, s: np.ndarray, lane: np.ndarray) -> None:
        """Ghosts in one lane do not drive through each other: a ghost that came
        closer than a safe gap to the one ahead falls in behind it at its speed.

        Along a lane sorted front to back, position'_i = min(position_i,
        position'_{i-1} - gap_i); with G the running sum of the gaps that is a
        running minimum of position + G, so it is done without a loop.
        """
        g = self._ghosts
        ok = ~np.isnan(s)
        if ok.sum() < 2:
            return
        idx = np.flatnonzero(ok)
        order = idx[np.lexsort((-s[idx], lane[idx]))]
        lanes, pos = lane[order], s[order]
        gap = GHOST_GAP_M + GHOST_HEADWAY_S * g.speed_mps[order]
        gap[0] = 0.0  # the front ghost of each lane
        gap[1:][lanes[1:] != lanes[:-1]] = 0.0
        fixed = np.empty_like(pos)
        for first, last in runs(lanes):
            acc = np.cumsum(gap[first:last])
            fixed[first:last] = np.minimum.accumulate(pos[first:last] + acc) - acc
        behind = fixed < pos - 1e-9
        if behind.any():
            leader_speed = np.concatenate(([np.inf], g.speed_mps[order][:-1]))
            moved = order[behind]
            g.pos_m[moved] -= (pos - fixed)[behind]
            s[moved] = fixed[behind]
            g.speed_mps[moved] = np.minimum(g.speed_mps[moved], leader_speed[behind])

    def _put_back(self, ghost: tuple, k: int) -> None:
        r, pos, speed, lane, factor, type_id = ghost
        route = self._route_list[r]
        vid = f"window.{self._count}"
        self._count += 1
        lane = min(lane, int(route.lanes[k]) - 1)
        self._vehicles.insert(vid, route.edges[k:], type_id, lane,
                              pos - float(route.starts_m[k]), speed, factor)
        self._pending[vid] = ghost
        self.inserted += 1

    def _route(self, edges: tuple[str, ...]) -> int:
        index = self._route_index.get(edges)
        if index is None:
            known = self.network.edges
            lengths = np.array([known[e].length_m if e in known else 0.0 for e in edges])
            starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
            s0 = np.array([self.coords.start_m.get(e, math.nan) for e in edges])
            lanes = np.array([known[e].lane_count if e in known else 1 for e in edges])
            on_route = np.array([e in self.coords.route_edges for e in edges])
            keys = np.array([self._edge_keys.setdefault(e, len(self._edge_keys) + 1)
                             for e in edges])
            index = len(self._route_list)
            self._route_list.append(_Route(edges, starts, float(lengths.sum()), s0, lanes,
                                           on_route, keys))
            self._route_index[edges] = index
        return index
