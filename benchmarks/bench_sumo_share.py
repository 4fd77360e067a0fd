"""SUMO's share of a decision, piece by piece, each against its floor.

``benchmarks/bench_env.py`` reports "SUMO stepping" (the time in
``Simulation.advance``) per decision of ``lanesim/Highway-v0``
(``highway3/dense`` as shipped: 0.5 s steps, warm-state resets, the 300 m /
600 m traffic window, image + sensor, random actions), and raw libsumo steps the
window's vehicles in much less. This benchmark says where the difference goes,
all in one process and one run:

* **env** — the env itself, episode after episode (resets included), with
  ``libsumo.simulationStep``, the three per-step lists (collisions, starting
  teleports, arrivals), ``get(Context)SubscriptionResults``, building the
  ``Neighbours`` table, ``Simulation.advance`` as a whole, the window's upkeep
  (``TrafficWindow.maintain``) and the reset's SUMO parts timed on their own.
  Before every SUMO step (untimed, subtracted) it counts the vehicles in SUMO
  and those in SUMO's insertion queue (``simulation.getPendingVehicles()``: the
  window's put-backs that have not entered yet, and the flows' new vehicles). The
  same episodes run once more without the probe (its own cost), once with the ego
  vector as the only observation (little Python between SUMO steps), and once
  with ``--max-depart-delay 0`` (one insertion try per vehicle; this changes what
  SUMO simulates). Three more episodes time the libsumo calls inside the upkeep.
* **replay** — SUMO's state saved from those episodes right after each upkeep
  (``simulation.saveState``: the ego, the window's vehicles and the put-backs
  waiting to enter), each loaded into bare libsumo with the env's own SUMO
  options, stepped ``--warmup-steps`` untimed (the first steps after a load cost
  up to 40 % more) and ``--steps`` timed, under cumulative configurations:
  (a) nothing else, the floor; (b1) + the ego's context subscription; (b2) + its
  variable and leader subscriptions; (c) + the three lists; (d) lanesim's own
  ``Simulation.advance`` (c + reading the results and building the snapshot);
  (e) d with the env's observation image and sensor computed between steps
  (untimed). Variants price the proposals on the same states: b2 with the env's
  random ego actions applied (untimed) before each step; a context subscription
  without the three constant variables (length, width, type; the table then
  built from a per-id cache, checked equal to lanesim's); context ranges of 50
  and 150 m; vehicles stuck in the insertion queue (a stopped blocker at the
  road's far end with ``--pending`` vehicles waiting on its spot, against the
  blocker alone). Loads of a saved state are timed against a load of the same
  network and routes without one.

Env episodes and replays alternate, and the replay configurations rotate their
order state by state, so the load of a shared machine hits all alike. Figures
are medians over steps, then the median over ``--repeats`` (range: over
repeats); ``mean`` notes are per decision. Compare only within one run.

Run: ``.venv/bin/python benchmarks/bench_sumo_share.py`` (6-15 minutes on 2
cores, by their load; ``--repeats 1 --episodes 2`` for a quick look; ``--help``
for the options). Warmed-up states are built first if missing (``env.warm``),
as ``bench_env.py`` does.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import statistics
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import libsumo
import numpy as np

from lanesim.core.errors import SumoError
from lanesim.env import LanesimEnv
from lanesim.observe.render import gray, observation_renderer
from lanesim.sim.episode_start import TrafficStart
from lanesim.sim.sumo import Neighbours, Simulation, SumoConfig, sumo_version
from lanesim.sim.sumo import reading as readmod
from lanesim.sim.sumo import simulation as simmod
from lanesim.sim.window import TrafficWindow

SCENARIO = "highway3/dense"
EGO = "ego"
_CTX = readmod.CMD_GET_VEHICLE_VARIABLE
_LENGTH, _WIDTH, _TYPE = readmod.LENGTH, readmod.WIDTH, readmod.TYPE
_CONSTANT = {_LENGTH, _WIDTH, _TYPE}  # a vehicle's, fixed for its life
#: The context subscription as it was before lanesim read the constants once per
#: vehicle (the "before" rows; lanesim's own is readmod.NEIGHBOUR_VARS).
NINE_VARS = (*readmod.NEIGHBOUR_VARS, _LENGTH, _WIDTH, _TYPE)


def ns() -> int:
    return time.perf_counter_ns()


def load_text() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f}"


def cpu_model() -> str:
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or "?"


# -- the env, instrumented ----------------------------------------------------------

class EnvProbe:
    """Times the SUMO-facing pieces of the env's decisions (class/module patches,
    active only inside :meth:`active`) and counts vehicles before each SUMO step."""

    def __init__(self) -> None:
        self.t: dict[str, int] = defaultdict(int)  # ns of this decision, by piece
        self.overhead = 0  # ns spent counting inside the timed region (subtracted)
        self.vehicles = self.pending = self.pending_window = 0
        self.windows: list[TrafficWindow] = []

    def _timed(self, key: str, fn):
        def wrapped(*args, **kwargs):
            t0 = ns()
            try:
                return fn(*args, **kwargs)
            finally:
                self.t[key] += ns() - t0
        return wrapped

    def _step(self, fn):
        def wrapped(*args, **kwargs):
            c0 = ns()
            pending = libsumo.simulation.getPendingVehicles()
            self.vehicles = libsumo.vehicle.getIDCount()
            self.pending = len(pending)
            self.pending_window = sum(v.startswith("window.") for v in pending)
            t0 = ns()
            self.overhead += t0 - c0
            try:
                return fn(*args, **kwargs)
            finally:
                self.t["sumo step"] += ns() - t0
        return wrapped

    @contextlib.contextmanager
    def active(self):
        saved = []

        def patch(owner, name, make):
            original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
            fn = original.__func__ if isinstance(original, staticmethod) else original
            new = make(fn)
            setattr(owner, name, staticmethod(new) if isinstance(original, staticmethod)
                    else new)
            saved.append((owner, name, original))

        patch(libsumo, "simulationStep", self._step)
        for name in ("getCollisions", "getStartingTeleportIDList", "getArrivedIDList"):
            patch(libsumo.simulation, name, lambda f: self._timed("lists", f))
        for name in ("getSubscriptionResults", "getContextSubscriptionResults"):
            patch(libsumo.vehicle, name, lambda f: self._timed("results", f))
        patch(simmod, "neighbours", lambda f: self._timed("neighbours", f))
        patch(Simulation, "advance", lambda f: self._timed("advance", f))
        patch(TrafficWindow, "maintain", lambda f: self._timed("maintain", f))
        patch(Simulation, "start", lambda f: self._timed("reset: load state", f))
        patch(Simulation, "add_ego", lambda f: self._timed("reset: insert ego", f))

        def window_start(f):
            timed = self._timed("reset: window start", f)

            def start(window, *args, **kwargs):
                self.windows.append(window)
                return timed(window, *args, **kwargs)
            return start
        patch(TrafficWindow, "start", window_start)
        try:
            yield
        finally:
            for owner, name, original in reversed(saved):
                setattr(owner, name, original)

    def take(self) -> dict[str, float]:
        """This decision's pieces (µs) and counts; resets the accumulators."""
        out = {k: v / 1e3 for k, v in self.t.items()}
        out["_overhead"] = self.overhead / 1e3
        out["vehicles"], out["pending"] = self.vehicles, self.pending
        out["pending window"] = self.pending_window
        self.t.clear()
        self.overhead = 0
        return out


def env_episode(env: LanesimEnv, probe: EnvProbe, seed: int, rng: np.random.Generator,
                every: int) -> tuple[list[dict], dict]:
    """One timed episode: per-decision rows and the reset's pieces (µs)."""
    with probe.active():
        probe.take()
        t0 = ns()
        env.reset(seed=seed)
        reset = probe.take()
        reset["reset"] = (ns() - t0) / 1e3 - reset["_overhead"]
        rows = []
        k = 0
        while True:
            action = int(rng.integers(0, 5))
            t0 = ns()
            _, _, terminated, truncated, _ = env.step(action)
            whole = (ns() - t0) / 1e3
            k += 1
            row = probe.take()
            row["whole"] = whole - row["_overhead"]
            row["advance"] = row.get("advance", 0.0) - row["_overhead"]
            row["upkeep"] = k % every == 0  # the window's upkeep ran in this decision
            rows.append(row)
            if terminated or truncated:
                break
    window = probe.windows[-1] if probe.windows else None
    reset["inserted"] = window.inserted if window else 0
    reset["refused"] = window.refused if window else 0
    return rows, reset


def plain_episode(env: LanesimEnv, seed: int, rng: np.random.Generator) -> list[float]:
    """The same episode without the probe: µs per decision (the probe's own cost)."""
    env.reset(seed=seed)
    out = []
    while True:
        action = int(rng.integers(0, 5))
        t0 = ns()
        _, _, terminated, truncated, _ = env.step(action)
        out.append((ns() - t0) / 1e3)
        if terminated or truncated:
            return out


# -- replays of saved states in bare libsumo ----------------------------------------

@dataclass(frozen=True)
class SavedState:
    path: Path
    seed: int
    target_speed_mps: float


@dataclass(frozen=True)
class Replay:
    """One configuration of a replay: what is added on top of bare stepping."""

    context_m: float | None = None  # the ego's context subscription and its range
    context_vars: tuple[int, ...] = NINE_VARS
    ego_vars: bool = False
    leader: bool = False
    lists: bool = False
    advance: bool = False  # lanesim's Simulation.advance does the step and the reading
    read: bool = False  # read the subscription results (without building Neighbours)
    blocker: bool = False
    pending: int = 0  # vehicles stuck in the insertion queue behind the blocker
    observe: bool = False  # with advance: draw the image and read the sensor between steps
    actions: bool = False  # random ego actions before each step, as the env applies them


def capture(env: LanesimEnv, seeds: list[int], every: int,
            folder: Path) -> list[SavedState]:
    """Run the first repeat's episodes (same seeds and actions) and save SUMO's state
    right after each window upkeep."""
    states = []
    for seed in seeds:
        rng = np.random.default_rng([0, seed])
        env.reset(seed=seed)
        k = 0
        while True:
            _, _, terminated, truncated, _ = env.step(int(rng.integers(0, 5)))
            k += 1
            if terminated or truncated:
                break
            if k % every == 0:
                path = folder / f"seed{seed}_{k:04d}.xml"
                libsumo.simulation.saveState(str(path))
                states.append(SavedState(path, seed, env.target_speed_mps))
    return states


class _StepTimer:
    """libsumo, with ``simulationStep`` timed (what the stand-in Simulation calls)."""

    def __init__(self) -> None:
        self.step_ns = 0

    def simulationStep(self, *args):  # noqa: N802 (libsumo's name)
        t0 = ns()
        try:
            return libsumo.simulationStep(*args)
        finally:
            self.step_ns = ns() - t0

    def __getattr__(self, name: str):
        return getattr(libsumo, name)


class Replayer:
    def __init__(self, env: LanesimEnv, steps: int, warmup: int, context_m: float) -> None:
        self.steps, self.warmup = steps, warmup
        self.loads: list[tuple[float, int]] = []  # (µs, vehicles in the state) per load
        #: (state, context results) kept for the Neighbours timing
        self.contexts: list[tuple[Path, dict]] = []
        self.context_m = context_m
        # The env's own SUMO options (a TrafficStart with a window: --eager-insert).
        self._start = TrafficStart(env.scenario, env.network, env.route, env._window)
        last = env.network.edges[env.route[-1]]
        self._far = (last.id, last.length_m - 5.0)
        self._sim = Simulation("libsumo")  # a stand-in around the loaded libsumo
        self._speed_mode = simmod._SPEED_MODE[env.scenario.ego.safety]
        self._lc_mode = simmod._LANE_CHANGE_MODE[env.scenario.ego.safety]
        obs = env.scenario.observation
        self._image = observation_renderer(env.network, env.renderer.options,
                                           obs.image_size_px, obs.image_across_m,
                                           obs.image_along_m, obs.image_ahead_fraction)
        self._sensor = env.sensor
        self._lanes = {e.id: e.lane_count for e in env.network.edges.values()}
        self._speed_step = env.scenario.ego.speed_step_mps
        self._max_speed = env.scenario.ego.max_speed_mps

    def run(self, state: SavedState, cfg: Replay) -> list[tuple[float, int, int, float]]:
        """Load ``state``, step it ``warmup`` steps untimed (the first steps after a load
        cost up to ~40 % more), then ``steps`` timed: per step (µs, vehicles, pending,
        µs of it in libsumo.simulationStep)."""
        config = self._start.sumo_config(state.seed, state.path)
        t0 = ns()
        libsumo.load(config.args())
        self.loads.append(((ns() - t0) / 1e3, libsumo.vehicle.getIDCount()
                           + len(libsumo.simulation.getPendingVehicles())))
        v = libsumo.vehicle
        # Not in a saved state (or set by the env at every decision): as the env has them.
        v.setSpeedMode(EGO, self._speed_mode)
        v.setLaneChangeMode(EGO, self._lc_mode)
        v.setSpeed(EGO, state.target_speed_mps)
        if cfg.blocker:
            self._block(cfg.pending)
        if cfg.ego_vars:
            v.subscribe(EGO, readmod.EGO_VARS)
        if cfg.leader:
            v.subscribeLeader(EGO, cfg.context_m)
        if cfg.context_m is not None:
            v.subscribeContext(EGO, _CTX, cfg.context_m, list(cfg.context_vars))
        sim = self._sim
        api = _StepTimer()
        if cfg.advance:
            sim._api, sim._ego_id, sim.config = api, EGO, config
        step = api.simulationStep
        simulation = libsumo.simulation
        out = []
        rng = np.random.default_rng([state.seed, int(state.path.stem.split("_")[-1])])
        target = state.target_speed_mps
        for k in range(self.warmup + self.steps):
            if cfg.actions:  # untimed, as LanesimEnv._apply: lane-change requests, speeds
                target = self._act(int(rng.integers(0, 5)), target)
            vehicles = v.getIDCount()
            pending = len(simulation.getPendingVehicles())
            t0 = ns()
            if cfg.advance:
                snap = sim.advance(1)
            else:
                step()
                if cfg.lists:
                    simulation.getCollisions()
                    simulation.getStartingTeleportIDList()
                    simulation.getArrivedIDList()
                if cfg.read:
                    v.getSubscriptionResults(EGO)
                    context = v.getContextSubscriptionResults(EGO)
            us = (ns() - t0) / 1e3
            if cfg.observe and snap.ego is not None:  # untimed: what the env does next
                gray(self._image.render(snap.ego, snap.neighbours))
                self._sensor.read(snap.ego, snap.neighbours)
            if k < self.warmup:
                continue
            out.append((us, vehicles, pending, api.step_ns / 1e3))
            if cfg.read and cfg.context_vars == NINE_VARS \
                    and len(self.contexts) < 4000:
                self.contexts.append((state.path, context))
        sim._api = sim._ego_id = None  # never let the stand-in close libsumo
        return out

    def _act(self, action: int, target: float) -> float:
        v = libsumo.vehicle
        if action in (0, 2):  # LANE_LEFT, LANE_RIGHT, when the lane exists and none is under way
            direction = 1 if action == 0 else -1
            lane = v.getLaneIndex(EGO) + direction
            if 0 <= lane < self._lanes.get(v.getRoadID(EGO), 0) \
                    and abs(v.getLateralLanePosition(EGO)) <= 0.05:
                v.changeLaneRelative(EGO, direction, 0.5)
        elif action in (3, 4):  # FASTER, SLOWER
            step = self._speed_step if action == 3 else -self._speed_step
            target = float(np.clip(target + step, 0.0, self._max_speed))
            v.setSpeed(EGO, target)
        return target

    def load_without_state(self, seed: int) -> float:
        """µs to load the same network and routes with no state (SUMO's fixed part)."""
        config = self._start.sumo_config(seed, None)
        t0 = ns()
        libsumo.load(config.args())
        return (ns() - t0) / 1e3

    def close(self) -> None:
        self._start.close()

    def _block(self, pending: int) -> None:
        """A stopped vehicle at the far end of the road (no traffic reaches it within a
        replay) and ``pending`` vehicles asked to enter on its spot: they never fit, so
        SUMO tries them again at every step (``--eager-insert``)."""
        edge, pos = self._far
        libsumo.route.add("bench_far", [edge])
        libsumo.vehicle.add("bench_blocker", "bench_far", depart="now", departLane="0",
                            departPos=f"{pos:g}", departSpeed="0")
        libsumo.simulationStep()  # untimed: puts the blocker there
        libsumo.vehicle.setSpeed("bench_blocker", 0.0)
        for i in range(pending):
            libsumo.vehicle.add(f"bench_stuck{i}", "bench_far", depart="now",
                                departLane="0", departPos=f"{pos:g}", departSpeed="0")


def replay_configs(context_m: float, pending: int) -> dict[str, Replay]:
    full = dict(context_m=context_m, ego_vars=True, leader=True)
    no_constants = tuple(readmod.NEIGHBOUR_VARS)
    return {
        "a": Replay(),
        "b1": Replay(context_m=context_m),
        "b2": Replay(**full),
        "c": Replay(**full, lists=True),
        "d": Replay(**full, advance=True),
        "e": Replay(**full, advance=True, observe=True),
        "read9": Replay(**full, lists=True, read=True),
        "read6": Replay(**{**full, "context_vars": no_constants}, lists=True, read=True),
        "ctx50": Replay(context_m=50.0),
        "ctx150": Replay(context_m=150.0),
        "actions": Replay(**full, actions=True),
        "blocker": Replay(blocker=True),
        "stuck": Replay(blocker=True, pending=pending),
    }


# -- building the Neighbours table: lanesim's and two alternatives -------------------

_P, _A, _S = readmod.POSITION, readmod.ANGLE, readmod.SPEED
_LP, _LI, _R = readmod.LANE_POSITION, readmod.LANE_INDEX, readmod.ROAD_ID


class ConstantsCache:
    """Length, width and type per vehicle id, read once (getters) when first seen: a
    context subscription of 6 variables instead of 9 then gives the same table, built
    as lanesim's ``reading.neighbours`` builds it. (Per episode: the window's ids restart at
    every episode.)"""

    def __init__(self, source: dict[str, tuple[float, float, str]]) -> None:
        self._source = source  # stands in for vehicle.getLength/getWidth/getTypeID
        self.known: dict[str, tuple[float, float, str]] = {}

    def build(self, context: dict) -> Neighbours:
        if not context:
            return Neighbours.empty()
        known, source = self.known, self._source
        ids = tuple(sorted(context))
        rows, road_ids, type_ids = [], [], []
        for vid in ids:
            r = context[vid]
            c = known.get(vid)
            if c is None:
                c = known[vid] = source[vid]
            x, y = r[_P]
            rows.append((x, y, r[_A], r[_S], c[0], c[1], r[_LP], r[_LI]))
            road_ids.append(r[_R])
            type_ids.append(c[2])
        table = np.array(rows, dtype=float).T.copy()
        return Neighbours(ids=ids, front_xy_m=np.ascontiguousarray(table[:2].T),
                          angle_deg=table[2], speed_mps=table[3], length_m=table[4],
                          width_m=table[5], lane_pos_m=table[6],
                          lane_index=table[7].astype(int), road_ids=tuple(road_ids),
                          type_ids=tuple(type_ids))


def same_table(a: Neighbours, b: Neighbours) -> bool:
    return (a.ids == b.ids and a.road_ids == b.road_ids and a.type_ids == b.type_ids
            and all(np.array_equal(getattr(a, f), getattr(b, f))
                    and getattr(a, f).dtype == getattr(b, f).dtype
                    for f in ("front_xy_m", "angle_deg", "speed_mps", "length_m", "width_m",
                              "lane_index", "lane_pos_m")))


def time_neighbours(kept: list[tuple[Path, dict]]) -> dict[str, float]:
    """Median µs per table over the kept context results (the ego taken out, as the
    env does); checks that the 6-variable table is lanesim's exactly. The cache
    starts empty for each replayed state (all misses at its first step, where the env
    would have most ids cached already)."""
    tags = [tag for tag, _ in kept]
    contexts = [{k: v for k, v in c.items() if k != EGO} for _, c in kept]
    slim = [{vid: {k: x for k, x in r.items() if k not in _CONSTANT} for vid, r in c.items()}
            for c in contexts]

    sources: dict[Path, dict] = defaultdict(dict)
    for tag, c in zip(tags, contexts, strict=True):
        sources[tag].update({vid: (r[_LENGTH], r[_WIDTH], r[_TYPE]) for vid, r in c.items()})

    def caches():
        cache, last = None, None
        for tag in tags:
            if tag != last:
                cache, last = ConstantsCache(sources[tag]), tag
            yield cache
    for tag, c, c6, cache in zip(tags, contexts, slim, caches(), strict=True):
        ref = readmod.neighbours(c, sources[tag])
        if not same_table(ref, cache.build(c6)):
            raise AssertionError("the 6-variable Neighbours table differs from lanesim's")
    out = {}
    for name in ("lanesim", "6 vars + cache"):
        times = []
        for tag, c6, cache in zip(tags, slim, caches(), strict=True):
            if name == "lanesim":
                t0 = ns()
                readmod.neighbours(c6, sources[tag])
            else:
                t0 = ns()
                cache.build(c6)
            times.append((ns() - t0) / 1e3)
        out[name] = median(times)
    out["neighbours"] = mean(len(c) for c in contexts)
    # New ids a step in the context, after a state's first step (the cache's misses).
    new = [len(set(contexts[i]) - set(contexts[i - 1])) for i in range(1, len(tags))
           if tags[i] == tags[i - 1]]
    out["new ids a step"] = mean(new)
    return out


# -- the window's upkeep: SUMO calls against Python ---------------------------------

class UpkeepAttribution:
    """Inside ``TrafficWindow.maintain`` only: time and count every libsumo call, per
    upkeep (so that medians over upkeeps can be taken: a shared machine's spikes)."""

    DOMAINS = ("vehicle", "simulation", "lane", "route", "vehicletype")

    def __init__(self) -> None:
        self.current: dict[str, list[int]] | None = None
        self.upkeeps: list[tuple[int, dict[str, list[int]]]] = []  # (ns, calls by name)

    @contextlib.contextmanager
    def active(self):
        saved = []
        for domain in self.DOMAINS:
            cls = getattr(libsumo, domain)
            for name, attr in list(vars(cls).items()):
                if isinstance(attr, staticmethod) and not name.startswith("_"):
                    setattr(cls, name, staticmethod(self._wrap(f"{domain}.{name}",
                                                               attr.__func__)))
                    saved.append((cls, name, attr))
        original = TrafficWindow.maintain

        def maintain(window, *args, **kwargs):
            self.current = defaultdict(lambda: [0, 0])
            t0 = ns()
            try:
                return original(window, *args, **kwargs)
            finally:
                self.upkeeps.append((ns() - t0, self.current))
                self.current = None
        TrafficWindow.maintain = maintain
        try:
            yield
        finally:
            TrafficWindow.maintain = original
            for cls, name, attr in saved:
                setattr(cls, name, attr)

    def _wrap(self, key: str, fn):
        def wrapped(*args, **kwargs):
            calls = self.current
            if calls is None:
                return fn(*args, **kwargs)
            t0 = ns()
            try:
                return fn(*args, **kwargs)
            finally:
                c = calls[key]
                c[0] += 1
                c[1] += ns() - t0
        return wrapped


def attribute_upkeep(env: LanesimEnv, seeds: list[int], every: int) -> dict[str, float]:
    """Episodes with every libsumo call inside the upkeep timed: medians over the
    upkeeps that did work (µs; calls), the wrappers' own cost included."""
    att = UpkeepAttribution()
    working = []
    with att.active():
        for seed in seeds:
            rng = np.random.default_rng([0, seed])
            env.reset(seed=seed)
            att.upkeeps.clear()
            while True:
                _, _, terminated, truncated, _ = env.step(int(rng.integers(0, 5)))
                if terminated or truncated:
                    break
            working += att.upkeeps[every - 1::every]  # the calls that did the upkeep
    names = sorted({k for _, calls in working for k in calls})
    out = {"upkeep": median(t / 1e3 for t, _ in working),
           "sumo calls": median(sum(c[1] for c in calls.values()) / 1e3
                                for _, calls in working),
           "calls": median(sum(c[0] for c in calls.values()) for _, calls in working)}
    out["python"] = median((t - sum(c[1] for c in calls.values())) / 1e3
                           for t, calls in working)
    for key in names:
        out[f"call {key}"] = trimmed_mean(calls[key][1] / 1e3 if key in calls else 0.0
                                          for _, calls in working)
        out[f"count {key}"] = mean(calls[key][0] if key in calls else 0
                                   for _, calls in working)
    return out


# -- the run ------------------------------------------------------------------------

def median(values) -> float:
    values = list(values)
    return statistics.median(values) if values else float("nan")


def mean(values) -> float:
    values = list(values)
    return statistics.fmean(values) if values else float("nan")


def trimmed_mean(values, cut: float = 0.1) -> float:
    """Mean without the largest ``cut`` share (a shared machine's spikes)."""
    values = sorted(values)
    return mean(values[:max(1, round(len(values) * (1 - cut)))])


@contextlib.contextmanager
def with_max_depart_delay(delay_s: float):
    """Episodes' SUMO options (those that load a warm state) plus
    ``--max-depart-delay``; the warm-ups, and so the warm states' cache, as shipped."""
    original = SumoConfig.args

    def args(config: SumoConfig) -> list[str]:
        out = original(config)
        if config.load_state is None:
            return out
        return [*out, "--max-depart-delay", f"{delay_s:g}"]

    SumoConfig.args = args
    try:
        yield
    finally:
        SumoConfig.args = original


def one_repeat(env: LanesimEnv, light: LanesimEnv | None, probe: EnvProbe,
               replayer: Replayer, states: list[SavedState], configs: dict[str, Replay],
               seeds: list[int], every: int, rep: int, mdd: bool) -> dict:
    env_rows: list[dict] = []
    resets: list[dict] = []
    mdd_rows: list[dict] = []
    mdd_resets: list[dict] = []
    replays: dict[str, list[tuple[float, int, int, int]]] = defaultdict(list)
    names = list(configs)
    slices = np.array_split(np.arange(len(states)), len(seeds))
    replayer.loads.clear()
    replayer.contexts.clear()
    bare_loads = []
    plain: list[float] = []
    mdd_failed = 0
    light_rows: list[dict] = []
    for i, seed in enumerate(seeds):
        if light is not None:  # one libsumo a process: one env running at a time
            env.close()
            rows, _ = env_episode(light, probe, seed, np.random.default_rng([rep, seed]), every)
            light_rows += rows
            light.close()
            env.reset(seed=seed)  # untimed: the cold start
        rows, reset = env_episode(env, probe, seed, np.random.default_rng([rep, seed]), every)
        env_rows += rows
        resets.append(reset)
        plain.extend(plain_episode(env, seed, np.random.default_rng([rep, seed])))
        if mdd:
            try:
                with with_max_depart_delay(0.0):
                    rows, reset = env_episode(env, probe, seed,
                                              np.random.default_rng([rep, seed]), every)
            except SumoError:  # the ego too gets one try: SUMO dropped it at the reset
                mdd_failed += 1
            else:
                mdd_rows += rows
                mdd_resets.append(reset)
        for j in slices[i]:
            shift = (int(j) + rep) % len(names)
            for name in names[shift:] + names[:shift]:
                for k, (us, veh, pend, st) in enumerate(replayer.run(states[j],
                                                                     configs[name])):
                    replays[name].append((us, veh, pend, k, st))
        bare_loads.append(replayer.load_without_state(seed))
    upkeep = attribute_upkeep(env, seeds[:3], every)
    return {"env": env_rows, "resets": resets, "mdd": mdd_rows, "mdd_resets": mdd_resets,
            "replays": replays, "loads": list(replayer.loads), "bare loads": bare_loads,
            "plain": plain, "mdd failed": mdd_failed, "light": light_rows,
            "neighbours": time_neighbours(replayer.contexts), "upkeep": upkeep}


def summarise(result: dict, every: int) -> dict[str, float]:
    """One repeat's figures (µs; counts)."""
    s: dict[str, float] = {}
    rows = result["env"]
    n = len(rows)
    for key in ("whole", "advance", "sumo step", "lists", "results", "neighbours"):
        s[f"env {key}"] = median(r.get(key, 0.0) for r in rows)
        s[f"env {key} mean"] = mean(r.get(key, 0.0) for r in rows)
    s["env advance rest"] = median(r["advance"] - r.get("sumo step", 0) - r.get("lists", 0)
                                   - r.get("results", 0) - r.get("neighbours", 0)
                                   for r in rows)
    up = [r for r in rows if r["upkeep"]]
    s["env maintain per upkeep"] = median(r.get("maintain", 0.0) for r in up)
    s["env maintain"] = s["env maintain per upkeep"] / every
    s["env maintain mean"] = sum(r.get("maintain", 0.0) for r in rows) / n
    # The SUMO step right after an upkeep (it inserts the put-backs) and the others.
    after = [rows[i]["sumo step"] for i in range(1, n) if rows[i - 1]["upkeep"]]
    other = [rows[i]["sumo step"] for i in range(1, n) if not rows[i - 1]["upkeep"]]
    s["env step after upkeep"], s["env step other"] = median(after), median(other)
    for key in ("vehicles", "pending", "pending window"):
        s[f"env {key}"] = mean(r[key] for r in rows)
    s["env steps with pending"] = mean(r["pending"] > 0 for r in rows)
    # Pending at a step that is not the first try after an upkeep: retries.
    s["env retries"] = mean(rows[i]["pending window"] for i in range(1, n)
                            if not rows[i - 1]["upkeep"])
    s["decisions"] = n
    s["episodes"] = len(result["resets"])
    per_episode = n / len(result["resets"])
    for key in ("reset", "reset: load state", "reset: insert ego", "reset: window start"):
        s[key] = median(r.get(key, 0.0) for r in result["resets"])
        s[f"{key} per decision"] = s[key] / per_episode
    s["inserted"] = sum(r["inserted"] for r in result["resets"])
    s["refused"] = sum(r["refused"] for r in result["resets"])
    s["mdd failed"] = result["mdd failed"]
    if result["mdd"]:
        m = result["mdd"]
        for key in ("whole", "advance", "sumo step"):
            s[f"mdd {key}"] = median(r.get(key, 0.0) for r in m)
        s["mdd vehicles"] = mean(r["vehicles"] for r in m)
        s["mdd pending"] = mean(r["pending"] for r in m)
        s["mdd steps with pending"] = mean(r["pending"] > 0 for r in m)
        s["mdd inserted"] = sum(r["inserted"] for r in result["mdd_resets"])
        s["mdd refused"] = sum(r["refused"] for r in result["mdd_resets"])
    s["plain whole"] = median(result["plain"])
    if result["light"]:
        for key in ("whole", "advance", "sumo step", "results", "neighbours"):
            s[f"light {key}"] = median(r.get(key, 0.0) for r in result["light"])
        s["light vehicles"] = mean(r["vehicles"] for r in result["light"])
    loads = np.array(result["loads"])
    s["load state"] = median(loads[:, 0])
    s["load vehicles"] = mean(loads[:, 1])
    s["load no state"] = median(result["bare loads"])
    for k, v in result["neighbours"].items():
        s[f"neighbours {k}"] = v
    for k, v in result["upkeep"].items():
        s[f"upkeep {k}"] = v
    for name, steps in result["replays"].items():
        s[f"replay {name}"] = median(x[0] for x in steps)
        s[f"replay {name} first"] = median(x[0] for x in steps if x[3] == 0)
        s[f"replay {name} vehicles"] = mean(x[1] for x in steps)
        s[f"replay {name} pending"] = mean(x[2] for x in steps)
        s[f"replay {name} steps"] = len(steps)
        s[f"replay {name} sumo step"] = median(x[4] for x in steps)
    return s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=9,
                        help="env episodes per repeat (240 decisions each), one seed each")
    parser.add_argument("--states", type=int, default=0,
                        help="saved states replayed per repeat (0: all of the episodes', one "
                             "per upkeep, ~59 an episode)")
    parser.add_argument("--steps", type=int, default=0,
                        help="timed steps per replay (0: one window upkeep period)")
    parser.add_argument("--warmup-steps", type=int, default=2,
                        help="untimed steps after each load (the first cost up to 40 %% more)")
    parser.add_argument("--pending", type=int, default=8,
                        help="vehicles kept waiting in the insertion-cost replay")
    parser.add_argument("--no-max-depart-delay", action="store_true",
                        help="skip the env episodes with --max-depart-delay 0")
    parser.add_argument("--no-light", action="store_true",
                        help="skip the env episodes with the ego vector as the only "
                             "observation")
    args = parser.parse_args()

    load_before = load_text()
    env = LanesimEnv(SCENARIO, backend="libsumo")
    light = None if args.no_light else LanesimEnv(SCENARIO, backend="libsumo", overrides={
        "observation": {"image": False, "sensor": False, "ego": True}})
    sc = env.scenario
    every = round(sc.traffic.window.upkeep_s / sc.episode.decision_interval_s)
    steps = args.steps or every
    context_m = max(sc.observation.reach_m, 100.0)  # as the env subscribes
    seeds = list(range(args.episodes))
    env.warm(seeds)
    probe = EnvProbe()
    replayer = Replayer(env, steps, args.warmup_steps, context_m)
    configs = replay_configs(context_m, args.pending)
    summaries = []
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_sumo_share-") as tmp:
        states = capture(env, seeds, every, Path(tmp))
        if args.states:
            states = states[::max(1, len(states) // args.states)][:args.states]
        for rep in range(args.repeats):
            result = one_repeat(env, light, probe, replayer, states, configs, seeds, every,
                                rep, not args.no_max_depart_delay)
            summaries.append(summarise(result, every))
            summaries[-1]["load 1 min"] = os.getloadavg()[0]
    wall = time.perf_counter() - t_start
    env.close()
    if light is not None:
        light.close()
    replayer.close()
    report(summaries, args, sc, context_m, every, steps, len(states), wall, load_before,
           load_text())


def report(summaries: list[dict], args, sc, context_m: float, every: int, steps: int,
           n_states: int, wall: float, load_before: str, load_after: str) -> None:
    def m(key: str) -> float:
        return median(s[key] for s in summaries if key in s)

    def spread(key: str) -> str:
        values = [s[key] for s in summaries if key in s]
        return f"{min(values):.0f}-{max(values):.0f}" if len(values) > 1 else ""

    def row(label: str, key: str | None = None, value: float | None = None,
            vehicles: str | None = None, pending: str | None = None, note: str = "") -> None:
        value = m(key) if value is None else value
        veh = f"{m(vehicles):8.1f}" if vehicles else " " * 8
        pend = f"{m(pending):8.2f}" if pending else " " * 8
        print(f"  {label:56s} {value:7.1f} {spread(key) if key else '':>9s} {veh} {pend}"
              f"  {note}".rstrip())

    def header(title: str, first: str = "µs") -> None:
        print(f"\n  {title:56s} {first:>7s} {'range':>9s} {'vehicles':>8s} {'pending':>8s}")

    print(f"SUMO's share of a decision: {SCENARIO} as shipped (step {sc.step_length_s:g} s, "
          f"window {sc.window.behind_m:g}/{sc.window.ahead_m:g} m, warm-state resets, "
          f"image+sensor, random actions, resets included)")
    print(f"machine: {platform.machine()} {cpu_model()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, SUMO {sumo_version()} (libsumo); load average "
          f"(1/5/15 min) {load_before} at start, {load_after} at end (shared machine: "
          f"compare within this run only)")
    print(f"{args.repeats} repeats, each: {m('decisions'):.0f} env decisions in "
          f"{m('episodes'):.0f} episodes (one seed each) and {n_states} states saved from "
          f"them, each replayed {steps} steps (after {args.warmup_steps} untimed) per "
          f"configuration, {m('replay a steps'):.0f} steps a configuration; {wall:.0f} s. "
          f"Figures: median of the repeats' medians (range: over repeats). 'vehicles': in "
          f"SUMO before each step; 'pending': in SUMO's insertion queue before each step.")

    print("load average (1 min) at the end of each repeat: " + ", ".join(
        f"{x['load 1 min']:.2f}" for x in summaries))

    base = m("replay a")
    header("(a)-(e): saved env states replayed in bare libsumo", "µs/step")
    row("(a) libsumo.simulationStep alone (the floor)", "replay a", vehicles="replay a vehicles",
        pending="replay a pending",
        note=f"{base / m('replay a vehicles'):.1f} µs per vehicle-step")
    prev = base
    for name, label in (("b1", f"(b1) + ego context subscription ({context_m:g} m, 9 vars)"),
                        ("b2", "(b2) + ego variable (11) and leader subscriptions"),
                        ("c", "(c) + collision/teleport/arrival lists"),
                        ("d", "(d) lanesim Simulation.advance (c + reading)"),
                        ("e", "(e) d, with the env's image + sensor between steps")):
        value = m(f"replay {name}")
        note = f"{value - prev:+6.1f} step, {value - base:+6.1f} on (a)"
        if name in ("d", "e"):
            note += f"; simulationStep {m(f'replay {name} sumo step'):.1f} of it"
        row(label, f"replay {name}", vehicles=f"replay {name} vehicles",
            pending=f"replay {name} pending", note=note)
        prev = value

    adv = m("env advance")
    step = m("env sumo step")
    header("the env itself, per decision (as shipped)", "µs")
    row("Simulation.advance = the 'SUMO share'", "env advance", vehicles="env vehicles",
        pending="env pending", note=f"mean {m('env advance mean'):.1f}; {adv - base:+.1f} "
        f"on (a) = {adv / base:.2f}x the floor")
    row("  libsumo.simulationStep", "env sumo step",
        note=f"{step - base:+.1f} on (a), {step - m('replay b2'):+.1f} on (b2), "
             f"{step - m('replay e sumo step'):+.1f} on (e)'s step")
    row("    the step after an upkeep (put-backs inserted)", "env step after upkeep")
    row("    the other steps", "env step other")
    row("  collision/teleport/arrival lists", "env lists")
    row("  get(Context)SubscriptionResults", "env results")
    row("  building Neighbours (_neighbours)", "env neighbours")
    row("  the rest (Snapshot, EgoState, guards, probe)", "env advance rest")
    row(f"window upkeep (maintain; each upkeep / {every})", "env maintain",
        note=f"mean {m('env maintain mean'):.1f}; {m('env maintain per upkeep'):.0f} an upkeep")
    row("  libsumo calls in an upkeep (attribution episodes)", "upkeep sumo calls",
        note=f"{m('upkeep calls'):.0f} calls; Python {m('upkeep python'):.0f}, whole "
             f"{m('upkeep upkeep'):.0f} an upkeep (wrappers included)")
    per_episode = m("decisions") / m("episodes")
    row("reset: load the warm state (per decision)", "reset: load state per decision",
        note=f"{m('reset: load state') / 1e3:.1f} ms a reset, {per_episode:.0f} decisions an "
             f"episode")
    row("reset: insert the ego (per decision)", "reset: insert ego per decision",
        note=f"{m('reset: insert ego') / 1e3:.1f} ms")
    row("reset: window start (per decision)", "reset: window start per decision",
        note=f"{m('reset: window start') / 1e3:.1f} ms")
    row("whole decision (env.step)", "env whole", note=f"mean {m('env whole mean'):.1f}; "
        f"without the probe {m('plain whole'):.1f}")
    if any("light advance" in x for x in summaries):
        la = m("light advance")
        row("ego vector only (no image/sensor): Simulation.advance", "light advance",
            vehicles="light vehicles", note=f"{la - adv:+.1f} on as shipped")
        row("  libsumo.simulationStep", "light sumo step",
            note=f"{m('light sumo step') - step:+.1f} on as shipped, "
                 f"{m('light sumo step') - m('replay b2'):+.1f} on (b2)")
        light_read = m("light results") + m("light neighbours")
        env_read = m("env results") + m("env neighbours")
        row("  get(Context)SubscriptionResults + Neighbours", value=light_read,
            note=f"{light_read - env_read:+.1f} on as shipped")
    print(f"  insertion queue: {m('env steps with pending'):.0%} of the env's SUMO steps "
          f"start with vehicles pending, {m('env pending'):.2f} on average "
          f"({m('env pending window'):.2f} the window's put-backs, the rest flows); "
          f"{m('env retries'):.2f} a step are retries (not a first try); the window put "
          f"back {m('inserted'):.0f} vehicles a repeat, {m('refused'):.0f} did not fit")

    header("proposals, priced on the same states / in the same run", "µs")
    r9, r6 = m("replay read9"), m("replay read6")
    row("(c) + reading, context of 9 vars", "replay read9")
    row("(c) + reading, context of 6 vars (no length/width/type)", "replay read6",
        note=f"{r6 - r9:+.1f} (SUMO filling + converting 3 vars fewer)")
    nl = m("neighbours lanesim")
    row(f"Neighbours table, lanesim ({m('neighbours neighbours'):.1f} vehicles)",
        "neighbours lanesim")
    row("  from 6 vars + a per-id cache of length/width/type", "neighbours 6 vars + cache",
        note=f"{m('neighbours 6 vars + cache') - nl:+.1f} (same table; tight loop; "
             f"{m('neighbours new ids a step'):.2f} new ids a step, 3 getters each)")
    row("(b2) + the env's random ego actions (not timed themselves)", "replay actions",
        note=f"{m('replay actions') - m('replay b2'):+.1f} on (b2): the ego's lane changes "
             f"and speed commands (what SUMO simulates)")
    b1 = m("replay b1")
    for name in ("ctx50", "ctx150"):
        row(f"(a) + context subscription of {name[3:]} m", f"replay {name}",
            note=f"{m(f'replay {name}') - b1:+.1f} on {context_m:g} m (b1)")
    blk, stuck = m("replay blocker"), m("replay stuck")
    row("(a) + a stopped blocker at the road's end", "replay blocker",
        vehicles="replay blocker vehicles", pending="replay blocker pending")
    per = (stuck - blk) / max(args.pending, 1)
    row(f"  + {args.pending} vehicles stuck in the insertion queue", "replay stuck",
        vehicles="replay stuck vehicles", pending="replay stuck pending",
        note=f"{stuck - blk:+.1f}: {per:.2f} µs per pending vehicle-step x "
             f"{m('env pending'):.2f} pending = {per * m('env pending'):.1f} µs a decision")
    if any("mdd whole" in x for x in summaries):
        row("env, --max-depart-delay 0: Simulation.advance", "mdd advance",
            vehicles="mdd vehicles", pending="mdd pending",
            note=f"{m('mdd advance') - adv:+.1f}; put back {m('mdd inserted'):.0f} a repeat "
                 f"(as shipped {m('inserted'):.0f}), {m('mdd vehicles'):.1f} vehicles in SUMO "
                 f"(as shipped {m('env vehicles'):.1f})")
        row("  libsumo.simulationStep", "mdd sumo step",
            note=f"{m('mdd sumo step') - step:+.1f}")
    if "mdd failed" in summaries[0]:
        print(f"  with --max-depart-delay 0 the ego itself could not be inserted at "
              f"{m('mdd failed'):.0f} of {m('episodes'):.0f} resets a repeat (SUMO drops it "
              f"after one try; the reset fails)")
    row("reset: libsumo.load of a saved state (replays)", "load state",
        note=f"{m('load vehicles'):.0f} vehicles")
    row("reset: libsumo.load of the same net + routes, no state", "load no state",
        note=f"{m('load state') - m('load no state'):+.1f} for the state's vehicles")
    top = sorted(((m(k), k[len("upkeep call "):]) for k in summaries[0]
                  if k.startswith("upkeep call ")), reverse=True)[:6]
    print("  the upkeep's libsumo calls (µs an upkeep, 10 % trimmed mean; calls): " + ", ".join(
        f"{name} {us:.0f} ({m(f'upkeep count {name}'):.1f})" for us, name in top))


if __name__ == "__main__":
    main()
