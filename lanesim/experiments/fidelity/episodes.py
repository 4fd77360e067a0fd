"""The fidelity guard's episodes, run in worker processes: a SUMO-driven baseline drives,
a probe samples the traffic around each ego at each decision, and each episode ends as
rows — one for a single ego, one per ego for a group of spread egos
(:class:`~lanesim.env.multi.ManyEgos`) — with that ego's traffic measures beside its KPIs.
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np

from lanesim.env.actions import Action
from lanesim.sim.sumo import Snapshot

#: baseline agent name → the env's ego driver.
DRIVERS = {"sumo": "sumo", "keep_lane": "sumo_keep_lane"}
NEAR_M = 100.0
TRUCK_PREFIX = "truck"


def vehicles_within(ego_centre_m: Sequence[float], centres_m: np.ndarray,
                    radius_m: float = NEAR_M) -> np.ndarray:
    """Mask of the vehicles whose centre is within ``radius_m`` of the ego's centre."""
    if len(centres_m) == 0:
        return np.zeros(0, dtype=bool)
    return np.hypot(*(np.asarray(centres_m) - np.asarray(ego_centre_m)).T) <= radius_m


def lane_shares(lane_counts: Counter, lanes: Sequence[int]) -> dict[int, float]:
    """Each lane's fraction of the pooled counts (NaN for every lane when there are none)."""
    total = sum(lane_counts.values())
    return {lane: lane_counts.get(lane, 0) / total if total else math.nan for lane in lanes}


class TrafficProbe:
    """The traffic around one ego: how many vehicles are within 100 m of it, and the lanes
    of the trucks among them, from the ego's snapshot at each decision."""

    def __init__(self) -> None:
        self.near_counts: list[int] = []
        self.truck_lanes: Counter = Counter()

    def sample(self, snap: Snapshot) -> None:
        nb = snap.neighbours
        near = vehicles_within(snap.ego.centre_m, nb.centres_m())
        self.near_counts.append(int(near.sum()))
        self.truck_lanes.update(int(lane) for lane, type_id, close
                                in zip(nb.lane_index, nb.type_ids, near, strict=True)
                                if close and type_id.startswith(TRUCK_PREFIX))

    def measures(self) -> dict[str, float]:
        row = {"vehicles_within_100m": statistics.fmean(self.near_counts)
               if self.near_counts else math.nan,
               "truck_samples": sum(self.truck_lanes.values())}
        lanes = range(max(self.truck_lanes, default=-1) + 1)
        row.update({f"truck_share_lane{k}": v for k, v in
                    lane_shares(self.truck_lanes, lanes).items()})
        return row


class ProbingIdle:
    """IDLE for every ego (ignored: SUMO drives), feeding each ego's :class:`TrafficProbe`.

    ``snapshots()`` gives each live ego's current snapshot by ego index. The episode
    loop asks once per decision for one ego, and once per live ego for a group
    (:func:`~lanesim.env.episode.run_group_episode`); the probes sample on the first ask
    of each decision (a new ``info["time_s"]``), so every ego is sampled once at the
    start of each of its decisions, as the single ego is, without a second episode loop.
    """

    def __init__(self, name: str, snapshots: Callable[[], dict[int, Snapshot | None]]) -> None:
        self.name, self.ego_driver, self.snapshots = name, DRIVERS[name], snapshots
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.probes: dict[int, TrafficProbe] = {}
        self._sampled_at: float | None = None

    def act(self, obs, info=None) -> int:
        if info["time_s"] != self._sampled_at:
            self._sampled_at = info["time_s"]
            for ego, snap in self.snapshots().items():
                if snap is not None and snap.ego is not None:
                    self.probes.setdefault(ego, TrafficProbe()).sample(snap)
        return int(Action.IDLE)

    def measures(self, ego: int = 0) -> dict[str, float]:
        """Ego ``ego``'s traffic measures over its episode."""
        return self.probes.get(ego, TrafficProbe()).measures()


def ego_snapshots(env) -> dict[int, Snapshot | None]:
    """Each live ego's snapshot by ego index (0 for a single-ego env)."""
    from lanesim.env.multi import ManyEgos

    if isinstance(env, ManyEgos):
        live = set(env.live)
        return {k: env.episodes[ego].snap for k, ego in enumerate(env.ids) if ego in live}
    return {0: env.unwrapped.snapshot}


_env = None
_env_key: tuple | None = None


def init_worker() -> None:
    import cv2

    cv2.setNumThreads(1)
    if "torch" in sys.modules:  # the SUMO drivers never load it; keep it at one thread if so
        sys.modules["torch"].set_num_threads(1)


def _env_for(scenario: str, overrides: dict, agent: str):
    """This worker's one env (libsumo: one simulation per process), kept across episodes:
    a group of egos when the scenario's ``[egos] count`` is above 1."""
    global _env, _env_key
    from lanesim.env.episode import make_env

    key = (scenario, json.dumps(overrides, sort_keys=True), agent)
    if _env_key != key:
        _close_env()
        _env = make_env(scenario, ego_driver=DRIVERS[agent], overrides=overrides)
        _env_key = key
    return _env


def _close_env() -> None:
    global _env, _env_key
    if _env is not None:
        _env.close()
    _env, _env_key = None, None


def settings(env) -> dict[str, object]:
    """The simulation settings in force (``episode.reference`` overrules the others; a
    group of egos starts from the whole road's warmed-up traffic and keeps a window
    around each ego)."""
    from lanesim.env.multi import ManyEgos

    many = isinstance(env, ManyEgos)
    scenario = env.sim_scenario if many else env.scenario
    window = env.scenario.window
    where = (f"{window.behind_m:g} m behind, {window.ahead_m:g} m ahead"
             f"{' of each ego' if many else ''}, upkeep every {window.upkeep_s:g} s"
             if window else "whole road")
    return {"step_length_s": scenario.step_length_s, "reset_mode": scenario.reset_mode,
            "window": where}


def run_task(task: tuple[str, str, dict, str, int, int]) -> list[dict]:
    """One episode of ``(config, scenario, overrides, agent, seed, egos)`` → its rows, one
    per ego; an episode that raised gives each of its ``egos`` an error row."""
    from lanesim.env.episode import error_row, run_episodes

    config, scenario, overrides, agent, seed, egos = task
    try:
        env = _env_for(scenario, overrides, agent)
        probe = ProbingIdle(agent, lambda: ego_snapshots(env))
        rows = [{**row, **probe.measures(int(row["ego"])), **settings(env)}
                for row in run_episodes(env, probe, seed, 0)]
    except Exception as err:  # one failed episode is reported and fails the guard
        _close_env()
        message = f"{type(err).__name__}: {err}"
        rows = [{**error_row(scenario, agent, seed, 0, message), "ego": ego}
                for ego in range(egos)]
    return [{"config": config, **row} for row in rows]
