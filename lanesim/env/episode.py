"""The one episode loop and the KPI row it ends in.

:func:`decisions` drives a :class:`~lanesim.env.policy.Policy` through an episode;
:func:`run_episode` turns it into a KPI row for the ``run`` CLI, the batch runner
and evaluation, so a KPI row means the same everywhere. :data:`COLUMNS` is the
row's column order (derived from the reward terms and the lane-detection KPIs);
:func:`error_row` is the row of an episode that raised. A group of egos
(``[egos] count`` > 1, :class:`~lanesim.env.multi.ManyEgos`) is driven by
:func:`run_group_episode`, one row per ego; :func:`make_env` and :func:`run_episodes`
pick the one a scenario needs.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

import lanesim
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import Scenario, load_scenario
from lanesim.core.seeds import episode_seed
from lanesim.env.lanesim_env import LanesimEnv
from lanesim.env.multi import ManyEgos
from lanesim.env.policy import Policy
from lanesim.env.rewards import TERMS
from lanesim.observe.lanes.monitor import KPI_COLUMNS as LANE_DETECTION_COLUMNS

#: The KPI columns, in the order they are written (DESIGN.md §5). The reward
#: columns follow the reward terms and the lane-detection ones the lane monitor
#: (empty unless [observation] lane_detection = true), so a new term or
#: detection KPI gets its column; a row with a column not listed here is refused.
#: An episode task's key; a row's key adds ``ego`` (0 when one ego drives).
KEY_COLUMNS = ["scenario", "agent", "seed", "episode"]
#: What a group of egos (``[egos] count`` > 1) did together, in each of its rows: how
#: many egos, their mean speed, collisions between two egos, the smallest distance
#: between two egos' centres (one ego: 1, its own speed, 0, empty).
GROUP_COLUMNS = ["egos", "group_avg_speed_mps", "ego_collisions", "min_ego_gap_m"]
COLUMNS = KEY_COLUMNS + [
    "ego", "avg_speed_mps", "avg_speed_kmh", "distance_m", "overtakes", "overtaken_by",
    "lane_changes", "lane_changes_per_km", "collisions", "min_ttc_s", "reason", "steps",
    "sim_time_s", "return", *(f"reward_{term}" for term in TERMS),
    "safety", *GROUP_COLUMNS, "sumo_seed", "wall_time_s", "sumo_version",
    "lanesim_version", *LANE_DETECTION_COLUMNS, "message",
]
COLUMN_SET = frozenset(COLUMNS)


def decisions(env: LanesimEnv, policy: Policy, seed: int, episode: int) -> Iterator[dict[str, Any]]:
    """Drive one episode of ``policy``; yield ``info`` after the reset and after each step.

    The episode's SUMO seed is :func:`~lanesim.core.seeds.episode_seed` of the pair; the
    generator ends with the step that terminates or truncates the episode.
    """
    sumo_seed = episode_seed(seed, episode)
    policy.reset(sumo_seed)
    obs, info = env.reset(seed=sumo_seed)
    yield info
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
        yield info
        if terminated or truncated:
            return


def run_episode(env: LanesimEnv, policy: Policy, seed: int, episode: int,
                frames: list[np.ndarray] | None = None) -> dict[str, Any]:
    """Drive one episode; return its KPI row. Rendered frames go into ``frames``."""
    for info in decisions(env, policy, seed, episode):
        if frames is not None:
            frames.append(env.video_frame())
        last = info
    row = _row(last["kpi"], policy, seed, episode, ego=0)
    row.update({"egos": 1, "group_avg_speed_mps": row["avg_speed_mps"],
                "ego_collisions": 0, "min_ego_gap_m": ""})
    return row


def _row(kpi: dict[str, Any], policy: Policy, seed: int, episode: int,
         ego: int) -> dict[str, Any]:
    kpi = dict(kpi)
    kpi["sumo_seed"] = kpi.pop("seed")
    return {"scenario": kpi.pop("scenario"), "agent": policy.name, "seed": seed,
            "episode": episode, "ego": ego, **kpi, "message": ""}


def run_group_episode(egos: ManyEgos, policy: Policy, seed: int, episode: int,
                      frames: list[np.ndarray] | None = None) -> list[dict[str, Any]]:
    """Drive one episode of a group of egos, ``policy`` acting for each; one KPI row per
    ego (``ego`` its index), each with the group's columns (:data:`GROUP_COLUMNS`).

    The episode ends when every ego's has; an ego whose episode ended leaves the road.
    ``frames`` gets the egos' frames side by side, one per decision.
    """
    sumo_seed = episode_seed(seed, episode)
    policy.reset(sumo_seed)
    results = egos.reset(seed=sumo_seed)
    obs = {ego: o for ego, (o, _) in results.items()}
    infos = {ego: i for ego, (_, i) in results.items()}
    rows: dict[str, dict[str, Any]] = {}
    min_gap_m = math.inf
    pairs: set[frozenset[str]] = set()
    while egos.live:
        if frames is not None:
            frames.append(egos.group_frame())
        min_gap_m = min(min_gap_m, egos.min_gap_m())
        results = egos.step({ego: policy.act(obs[ego], infos[ego]) for ego in egos.live})
        for ego, (o, _, terminated, truncated, info) in results.items():
            obs[ego], infos[ego] = o, info
            for c in egos.episodes[ego].snap.collisions:
                if c.other_id in egos.episodes:
                    pairs.add(frozenset((ego, c.other_id)))
            if terminated or truncated:
                rows[ego] = _row(info["kpi"], policy, seed, episode, egos.ids.index(ego))
                egos.park(ego)
    group = {"egos": len(egos.ids),
             "group_avg_speed_mps": float(np.mean([r["avg_speed_mps"] for r in rows.values()])),
             "ego_collisions": len(pairs),
             "min_ego_gap_m": round(min_gap_m, 3) if math.isfinite(min_gap_m) else ""}
    return [{**rows[ego], **group} for ego in egos.ids]


def make_env(scenario, ego_driver: str = "agent", overrides: dict | None = None,
             backend: str = "auto", gui: bool = False) -> LanesimEnv | ManyEgos:
    """The env a scenario's episodes run in: a :class:`ManyEgos` group when its
    ``[egos] count`` is above 1, else a :class:`LanesimEnv`."""
    sc = load_scenario(scenario, overrides) if not isinstance(scenario, Scenario) else \
        (scenario.replace(**overrides) if overrides else scenario)
    if sc.egos.count > 1:
        if gui:
            raise LanesimError("--gui", "sumo-gui shows one ego's episode",
                               "drop --gui; write a --video of the group instead")
        return ManyEgos(sc, ego_driver=ego_driver, backend=backend)
    return LanesimEnv(sc, ego_driver=ego_driver, backend=backend, gui=gui)


def run_episodes(env: LanesimEnv | ManyEgos, policy: Policy, seed: int, episode: int,
                 frames: list[np.ndarray] | None = None) -> list[dict[str, Any]]:
    """One episode's KPI rows: one for a single ego, one per ego for a group."""
    if isinstance(env, ManyEgos):
        return run_group_episode(env, policy, seed, episode, frames)
    return [run_episode(env, policy, seed, episode, frames)]


def error_row(scenario: str, agent: str, seed: int, episode: int, message: str) -> dict[str, Any]:
    """The row of an episode that raised: its key, ``reason=error`` and the message."""
    from lanesim.sim.sumo import sumo_version

    row: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    row.update({"scenario": scenario, "agent": agent, "seed": seed, "episode": episode,
                "ego": 0,
                "reason": "error", "sumo_seed": episode_seed(seed, episode),
                "sumo_version": sumo_version(), "lanesim_version": lanesim.__version__,
                "message": " ".join(message.split())})  # one line: CSV readers thank us
    return row


def row_key(row: dict[str, Any]) -> tuple[str, str, int, int]:
    """The key of the episode task a row belongs to (every ego of a group shares it)."""
    return (row["scenario"], row["agent"], int(row["seed"]), int(row["episode"]))
