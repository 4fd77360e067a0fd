"""One running SUMO simulation, seen from the ego vehicle.

:class:`Simulation` owns the connection to SUMO: it starts SUMO with explicit
options, reloads it for each new episode (``load``, about 10 ms, instead of a
restart), inserts and commands the ego, and after every decision hands back a
:class:`Snapshot` of the ego and its neighbourhood read from subscriptions
(one context subscription for the neighbours, one variable subscription for the
ego) rather than per-vehicle getters.

Backends: ``libsumo`` runs SUMO in this process (fastest); ``traci`` talks to
a SUMO (or sumo-gui) process over a socket. libsumo allows one simulation per
process (sumo#7694), so the default, ``auto``, takes libsumo when it is free
and TraCI when another simulation of this process holds it (one
:class:`SecondSimulationWarning`): an evaluation env beside a training env,
``check_env``'s render check and notebooks just work. The choice is made at
each cold start, so closing the libsumo simulation frees libsumo for the next
one. An explicit ``libsumo`` start while libsumo is taken is an error. Fast
parallel simulations belong in separate processes.
"""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path
from typing import Literal

from lanesim.core.errors import LanesimError, SumoError
from lanesim.sim.sumo.binaries import binary
from lanesim.sim.sumo.config import SumoConfig
from lanesim.sim.sumo.reading import (
    CMD_GET_VEHICLE_VARIABLE,
    EGO_VARS,
    NEIGHBOUR_VARS,
    ego_state,
    neighbours,
)
from lanesim.sim.sumo.traci_link import close_quietly, connect_traci
from lanesim.sim.sumo.types import Collision, Neighbours, Snapshot
from lanesim.sim.sumo.untrusted_xml import check_once

Backend = Literal["auto", "libsumo", "traci"]
BACKENDS: tuple[str, ...] = ("auto", "libsumo", "traci")
SafetyMode = Literal["sumo", "none"]

#: Speed-mode and lane-change-mode bit sets per safety mode (SUMO's TraCI docs).
#: "sumo": all safe-speed checks (31); lane changes only on request, checked
#: against the gaps of others (512), plus strategic changes that do not
#: conflict with a request (1) so the ego is not stranded where its lane ends.
#: "none": physical acceleration limits only (6) and requests executed as
#: given (1 keeps the strategic changes), so collisions can happen.
_SPEED_MODE = {"sumo": 31, "none": 6}
_LANE_CHANGE_MODE = {"sumo": 513, "none": 1}
#: SUMO driving the ego itself (the `sumo` baseline): its default modes. The
#: `keep_lane` baseline keeps SUMO's speed control but only the strategic lane
#: changes a route forces (where its lane ends), none for speed or courtesy.
_SUMO_DRIVER_LANE_CHANGE_MODE = {"sumo_driver": 1621, "sumo_keep_lane": 1}
#: Neighbours' sizes kept at most (a simulation that runs for hours meets hundreds of
#: thousands of vehicles); past it they are read again as they come into range.
SHAPE_CACHE_MAX = 20_000

_labels = itertools.count()


class SecondSimulationWarning(UserWarning):
    """``backend="auto"`` found libsumo taken in this process and fell back to TraCI."""


def libsumo_in_use() -> bool:
    """Whether a libsumo simulation is loaded in this process (SUMO's own record)."""
    import libsumo

    return bool(libsumo.simulation.isLoaded())


def sumo_version() -> str:
    """SUMO's version string, e.g. '1.28.0', read from the pinned wheel."""
    from importlib.metadata import version

    return version("eclipse-sumo")


class Simulation:
    """Owns one SUMO run; start with :meth:`start`, reset with :meth:`start` again.

    ``backend="libsumo"`` runs SUMO in this process; ``backend="traci"`` talks
    to a SUMO (or, with ``gui=True``, sumo-gui) process over a socket;
    ``backend="auto"`` (the default) picks libsumo when no other simulation of
    this process holds it, else TraCI. :attr:`backend` is the one in use while
    running (the requested one before the first start).
    """

    def __init__(self, backend: Backend = "auto", gui: bool = False) -> None:
        if backend not in BACKENDS:
            raise LanesimError("backend", f"unknown SUMO backend {backend!r}",
                               f"use one of {', '.join(map(repr, BACKENDS))}")
        if gui and backend == "libsumo":
            raise LanesimError("backend", "sumo-gui needs the TraCI backend",
                               "pass backend='traci' (or 'auto') with gui=True")
        self.requested_backend = backend
        self.backend = backend
        self.gui = gui
        self._api = None  # libsumo module or a traci connection
        self._traci_label: str | None = None
        self._ego_id: str | None = None  # the first ego: the one ego-less calls address
        self._egos: list[str] = []
        self._context_range_m: dict[str, float] = {}
        self._departed: set[str] = set()
        self._shape_cache: dict[str, tuple[float, float, str]] = {}
        self.config: SumoConfig | None = None

    # -- lifecycle -----------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._api is not None

    def start(self, config: SumoConfig) -> None:
        """Start SUMO, or reload the running one with a new configuration.

        Its input files are read first by a parser that refuses DTDs and entities
        (:mod:`~lanesim.sim.sumo.untrusted_xml`; once per file version), on either
        backend: SUMO's own parser would expand them."""
        inputs = (config.net_file, *config.route_files,
                  *((config.load_state,) if config.load_state else ()))
        for path in inputs:
            check_once(path)
        self._ego_id, self._egos = None, []
        self._shape_cache = {}  # vehicle ids may stand for other vehicles in a new run
        if self._api is not None:
            try:
                self._guard(lambda: self._api.load(config.args()), "reloading SUMO")
            except SumoError:
                self.close()
                raise
            self.config = config
            return
        self.backend = self._choose_backend()
        if self.backend == "libsumo":
            import libsumo

            if libsumo.simulation.isLoaded():
                raise LanesimError(
                    "libsumo", "a SUMO simulation is already running in this process",
                    "libsumo allows one simulation per process (sumo#7694); close it "
                    "first or use separate processes")
            try:
                self._guard(lambda: libsumo.start([binary("sumo"), *config.args()]),
                            "starting SUMO")
            except SumoError:
                close_quietly(libsumo)  # a failed start can leave libsumo half-loaded
                raise
            self._api = libsumo
        else:
            label = f"lanesim-{next(_labels)}"
            cmd = [binary("sumo-gui" if self.gui else "sumo"), *config.args()]
            if self.gui:
                cmd += ["--start", "true", "--quit-on-end", "true"]
            self._api = self._guard(lambda: connect_traci(cmd, label), "starting SUMO")
            self._traci_label = label
        self.config = config

    def _choose_backend(self) -> str:
        if self.requested_backend != "auto":
            return self.requested_backend
        if self.gui:
            return "traci"
        if not libsumo_in_use():
            return "libsumo"
        # The message is constant and raised from here, so Python shows it once per process.
        warnings.warn(
            "libsumo is already running a simulation in this process (one per process, "
            "sumo#7694): further simulations use TraCI (a SUMO process over a socket, "
            "slower, same results); close the first one to free libsumo",
            SecondSimulationWarning, stacklevel=1)
        return "traci"

    def close(self) -> None:
        """Close SUMO (freeing libsumo); calling it again, or before start, does nothing."""
        api, self._api = self._api, None
        self._ego_id, self._egos = None, []
        self.backend = self.requested_backend  # an "auto" restart chooses again
        if api is not None:
            close_quietly(api)

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _guard(self, call, doing: str):
        """Run a SUMO call, turning SUMO's exceptions into SumoError with its message."""
        try:
            return call()
        except LanesimError:
            raise
        except Exception as err:  # libsumo.TraCIException, traci.FatalTraCIError, ...
            message = str(err).strip() or type(err).__name__
            raise SumoError("sumo", f"{doing}: {message}",
                            "see SUMO's message; check the network and route files") from err

    @property
    def api(self):
        if self._api is None:
            raise LanesimError("simulation", "SUMO is not running", "call start() first")
        return self._api

    # -- time ----------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return float(self.api.simulation.getTime())

    def advance(self, steps: int) -> Snapshot:
        """Run ``steps`` SUMO steps, collecting collisions, teleports and arrival.

        One SUMO call when there is no ego yet (the warm-up) or one step per
        decision. With several steps per decision they are run one by one:
        SUMO lists only the last step's collisions, and a brief one in between
        must not be missed.
        """
        api = self.api
        ego = self._ego_id
        if ego is None:
            step_s = self.config.step_length_s if self.config else 0.1
            target = api.simulation.getTime() + steps * step_s
            self._guard(lambda: api.simulationStep(target), "stepping SUMO")
            return self.snapshot([], False, False)
        return self.advance_egos(steps, (ego,))[ego]

    def advance_egos(self, steps: int, egos: tuple[str, ...]) -> dict[str, Snapshot]:
        """Run ``steps`` SUMO steps for every ego at once; each ego's :class:`Snapshot`.

        A collision between two egos is in both egos' snapshots (each sees the other as
        ``other_id``). The steps stop early only when every ego has arrived.
        """
        api = self.api
        watched = set(egos)
        collisions: dict[str, list[Collision]] = {e: [] for e in egos}
        teleported: set[str] = set()
        arrived: set[str] = set()
        self._departed = set()
        for _ in range(steps):
            self._guard(api.simulationStep, "stepping SUMO")
            self._departed.update(api.simulation.getDepartedIDList())
            for c in api.simulation.getCollisions():
                for ego in (c.collider, c.victim):
                    if ego in watched:
                        other = c.victim if ego == c.collider else c.collider
                        collisions[ego].append(Collision(other, c.type, ego == c.collider))
            teleported.update(watched.intersection(
                api.simulation.getStartingTeleportIDList()))
            arrived.update(watched.intersection(api.simulation.getArrivedIDList()))
            if arrived == watched:
                break
        return {e: self.snapshot(collisions[e], e in teleported, e in arrived, e)
                for e in egos}

    def save_state(self, path: Path) -> None:
        """Save the whole simulation state (vehicles, flows, time) for ``load_state``."""
        self._guard(lambda: self.api.simulation.saveState(str(path)), "saving SUMO's state")

    # -- ego -----------------------------------------------------------------

    def add_ego(self, ego_id: str, route_edges: tuple[str, ...], type_id: str,
                lane_index: int, depart_pos_m: float, context_range_m: float = 100.0,
                max_wait_s: float = 120.0) -> Snapshot:
        """Insert the ego and step until SUMO has placed it; then subscribe.

        SUMO delays an insertion while the spot is occupied; waiting longer than
        ``max_wait_s`` is an error (the scenario is too dense at that spot).
        """
        snaps = self.add_egos([(ego_id, route_edges, lane_index, depart_pos_m)], type_id,
                              context_range_m, max_wait_s)
        return snaps[ego_id]

    def add_egos(self, egos: list[tuple[str, tuple[str, ...], int, float]], type_id: str,
                 context_range_m: float = 100.0,
                 max_wait_s: float = 120.0) -> dict[str, Snapshot]:
        """Insert egos ``(id, route edges, lane index, position on the route's first
        edge)`` at once, step until SUMO has placed them all, subscribe each; their
        snapshots."""
        api = self.api
        for ego_id, route_edges, lane_index, depart_pos_m in egos:
            self._add_vehicle(ego_id, route_edges, type_id, lane_index, depart_pos_m)
        waiting = {ego_id for ego_id, *_ in egos}
        step_s = self.config.step_length_s if self.config else 0.1
        for _ in range(int(max_wait_s / step_s) + 1):
            self._guard(api.simulationStep, "stepping SUMO")
            waiting.difference_update(api.simulation.getDepartedIDList())
            if not waiting:
                break
        else:
            what = "the ego" if len(egos) == 1 else f"{len(waiting)} of {len(egos)} egos"
            raise SumoError("ego" if len(egos) == 1 else "egos",
                            f"SUMO could not insert {what} within {max_wait_s:g} s",
                            "lower the traffic density or move the ego's depart position"
                            if len(egos) == 1 else
                            "lower the traffic density, the ego count or egos.gap_m")
        for ego_id, *_ in egos:
            self._subscribe_ego(ego_id, context_range_m)
        return {ego_id: self.snapshot([], False, False, ego_id) for ego_id, *_ in egos}

    def _add_vehicle(self, ego_id: str, route_edges: tuple[str, ...], type_id: str,
                     lane_index: int, depart_pos_m: float) -> None:
        """Ask SUMO to insert ``ego_id`` at the start of ``route_edges`` in the next step,
        at the highest safe speed."""
        api = self.api
        route_id = f"{ego_id}_route{next(_labels)}"
        self._guard(lambda: api.route.add(route_id, list(route_edges)), "adding an ego route")
        self._guard(
            lambda: api.vehicle.add(ego_id, route_id, typeID=type_id, depart="now",
                                    departLane=str(lane_index), departPos=f"{depart_pos_m:g}",
                                    departSpeed="max"),
            "adding an ego")

    def _subscribe_ego(self, ego_id: str, context_range_m: float) -> None:
        api = self.api
        if self._ego_id is None:
            self._ego_id = ego_id
        if ego_id not in self._egos:
            self._egos.append(ego_id)
        self._context_range_m[ego_id] = context_range_m
        api.vehicle.subscribe(ego_id, EGO_VARS)
        api.vehicle.subscribeLeader(ego_id, context_range_m)
        api.vehicle.subscribeContext(ego_id, CMD_GET_VEHICLE_VARIABLE, context_range_m,
                                     NEIGHBOUR_VARS)

    def respawn_ego(self, ego_id: str, route_edges: tuple[str, ...], type_id: str,
                    lane_index: int, depart_pos_m: float) -> None:
        """Take an ego off the road and ask SUMO to insert it afresh at the start of
        ``route_edges`` (lane, position; the highest safe speed) in the next step; it is
        on the road once :meth:`ego_departed` says so, then :meth:`watch_ego` it.

        A fresh vehicle, not a moved one: SUMO 1.28's ``moveTo`` keeps a vehicle in its
        old place in its lane's order when moved along the same lane, carries on a lane
        change in progress, and crashes libsumo when a vehicle is moved to another edge
        mid-change."""
        self.remove_ego(ego_id)
        self._add_vehicle(ego_id, route_edges, type_id, lane_index, depart_pos_m)

    def ego_departed(self, ego_id: str) -> bool:
        """Whether SUMO inserted ``ego_id`` in the last step."""
        return ego_id in self._departed

    def watch_ego(self, ego_id: str, context_range_m: float) -> Snapshot:
        """Subscribe an ego SUMO has just inserted; what it sees now."""
        self._subscribe_ego(ego_id, context_range_m)
        return self.snapshot([], False, False, ego_id)

    def remove_ego(self, ego_id: str) -> None:
        """Take an ego off the road (its subscriptions with it)."""
        api = self.api
        if ego_id in api.simulation.getPendingVehicles():  # not inserted yet
            self._guard(lambda: api.vehicle.remove(ego_id), "removing an ego")
        elif ego_id in api.vehicle.getIDList():
            # Subscriptions first: SUMO would answer them for a vehicle it no longer knows.
            api.vehicle.unsubscribe(ego_id)
            api.vehicle.unsubscribeContext(ego_id, CMD_GET_VEHICLE_VARIABLE,
                                           self._context_range_m.get(ego_id, 100.0))
            self._guard(lambda: api.vehicle.remove(ego_id), "removing an ego")
        if ego_id in self._egos:
            self._egos.remove(ego_id)

    def lane_vehicles(self, lane_id: str) -> list[tuple[str, float, float]]:
        """(id, front position along the lane, speed) of the vehicles on a lane (getters:
        for the rare look-up, such as finding room for a respawn)."""
        api = self.api
        return [(v, float(api.vehicle.getLanePosition(v)), float(api.vehicle.getSpeed(v)))
                for v in api.lane.getLastStepVehicleIDs(lane_id)]

    def set_control(self, mode: SafetyMode | Literal["sumo_driver", "sumo_keep_lane"],
                    ego: str | None = None) -> None:
        """Who decides: the agent with or without SUMO's safety checks, or SUMO itself."""
        api, ego = self.api, self._require_ego(ego)
        if mode in _SUMO_DRIVER_LANE_CHANGE_MODE:
            api.vehicle.setSpeedMode(ego, _SPEED_MODE["sumo"])
            api.vehicle.setLaneChangeMode(ego, _SUMO_DRIVER_LANE_CHANGE_MODE[mode])
            api.vehicle.setSpeed(ego, -1)  # hand speed back to the car-following model
            return
        if mode not in _SPEED_MODE:
            raise LanesimError("ego.safety", f"unknown safety mode {mode!r}",
                               "use 'sumo' or 'none'")
        api.vehicle.setSpeedMode(ego, _SPEED_MODE[mode])
        api.vehicle.setLaneChangeMode(ego, _LANE_CHANGE_MODE[mode])

    def set_target_speed(self, speed_mps: float, ego: str | None = None) -> None:
        self.api.vehicle.setSpeed(self._require_ego(ego), float(speed_mps))

    def change_lane(self, direction: int, hold_s: float, ego: str | None = None) -> None:
        """Ask for a lane change left (+1) or right (-1); the request lasts ``hold_s``."""
        self.api.vehicle.changeLaneRelative(self._require_ego(ego), int(direction),
                                            float(hold_s))

    def _require_ego(self, ego: str | None = None) -> str:
        """``ego``, or the only (first) ego when None."""
        if ego is not None:
            return ego
        if self._ego_id is None:
            raise LanesimError("simulation", "no ego vehicle", "call add_ego() first")
        return self._ego_id

    # -- reading -------------------------------------------------------------

    def snapshot(self, collisions: list[Collision], teleported: bool,
                 arrived: bool, ego: str | None = None) -> Snapshot:
        """What ``ego`` (default: the first) sees after the last step."""
        api, ego_id = self.api, (ego if ego is not None else self._ego_id)
        time_s = float(api.simulation.getTime())
        if ego_id is None or arrived:
            return Snapshot(time_s, None, Neighbours.empty(), collisions, teleported, arrived)
        ego = ego_state(api.vehicle.getSubscriptionResults(ego_id))
        if ego is None:
            # The ego left the network (or is mid-teleport): no state to read.
            return Snapshot(time_s, None, Neighbours.empty(), collisions, teleported, arrived)
        context = api.vehicle.getContextSubscriptionResults(ego_id) or {}
        context.pop(ego_id, None)
        return Snapshot(time_s, ego, neighbours(context, self._shapes(context)), collisions,
                        teleported, arrived)

    def _shapes(self, context: dict) -> dict[str, tuple[float, float, str]]:
        """(length, width, type) of every vehicle in ``context``, read by getters the
        first time one is seen in this simulation and kept."""
        shapes, api = self._shape_cache, self.api
        if len(shapes) > SHAPE_CACHE_MAX:  # a long run: forget the vehicles long gone
            shapes.clear()
        for vid in context:
            if vid not in shapes:
                shapes[vid] = (float(api.vehicle.getLength(vid)),
                               float(api.vehicle.getWidth(vid)), api.vehicle.getTypeID(vid))
        return shapes

