"""The one episode loop and the KPI row it ends in.

:func:`decisions` drives a :class:`~lanesim.env.policy.Policy` through an episode;
:func:`run_episode` turns it into a KPI row for the ``run`` CLI, the batch runner
and evaluation, so a KPI row means the same everywhere. :data:`COLUMNS` is the
row's column order (derived from the reward terms and the lane-detection KPIs);
:func:`error_row` is the row of an episode that raised.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

import lanesim
from lanesim.core.seeds import episode_seed
from lanesim.env.lanesim_env import LanesimEnv
from lanesim.env.policy import Policy
from lanesim.env.rewards import TERMS
from lanesim.observe.lanes.monitor import KPI_COLUMNS as LANE_DETECTION_COLUMNS

#: The KPI columns, in the order they are written (DESIGN.md §5). The reward
#: columns follow the reward terms and the lane-detection ones the lane monitor
#: (empty unless [observation] lane_detection = true), so a new term or
#: detection KPI gets its column; a row with a column not listed here is refused.
KEY_COLUMNS = ["scenario", "agent", "seed", "episode"]
COLUMNS = KEY_COLUMNS + [
    "avg_speed_mps", "avg_speed_kmh", "distance_m", "overtakes", "overtaken_by",
    "lane_changes", "lane_changes_per_km", "collisions", "min_ttc_s", "reason", "steps",
    "sim_time_s", "return", *(f"reward_{term}" for term in TERMS),
    "safety", "sumo_seed", "wall_time_s", "sumo_version", "lanesim_version",
    *LANE_DETECTION_COLUMNS, "message",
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
    kpi = dict(last["kpi"])
    kpi["sumo_seed"] = kpi.pop("seed")
    row = {"scenario": kpi.pop("scenario"), "agent": policy.name, "seed": seed,
           "episode": episode, **kpi, "message": ""}
    return row


def error_row(scenario: str, agent: str, seed: int, episode: int, message: str) -> dict[str, Any]:
    """The row of an episode that raised: its key, ``reason=error`` and the message."""
    from lanesim.sim.sumo import sumo_version

    row: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    row.update({"scenario": scenario, "agent": agent, "seed": seed, "episode": episode,
                "reason": "error", "sumo_seed": episode_seed(seed, episode),
                "sumo_version": sumo_version(), "lanesim_version": lanesim.__version__,
                "message": " ".join(message.split())})  # one line: CSV readers thank us
    return row


def row_key(row: dict[str, Any]) -> tuple[str, str, int, int]:
    return (row["scenario"], row["agent"], int(row["seed"]), int(row["episode"]))
