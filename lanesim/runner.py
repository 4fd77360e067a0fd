"""Run a policy through episodes and collect their KPI rows.

One loop drives an episode (:func:`decisions`); :func:`run_episode` turns it
into a KPI row for the ``run`` CLI, the batch runner and evaluation, so a KPI
row means the same everywhere, and :func:`scenario_frames` into scored
lane-detection frames for ``lanesim detect`` and ``tools/bench_lanes.py``. Rows
are appended to ``episodes.csv`` and flushed as each episode finishes, so a
crash loses nothing that finished.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import lanesim
from lanesim.atomic import atomic_open, atomic_path
from lanesim.env import HighwayEnv
from lanesim.errors import LanesimError
from lanesim.lanes.monitor import KPI_COLUMNS as LANE_DETECTION_COLUMNS
from lanesim.lanes.monitor import LaneMonitor
from lanesim.rewards import TERMS
from lanesim.seeds import episode_seed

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
_COLUMN_SET = frozenset(COLUMNS)


def decisions(env: HighwayEnv, policy, seed: int, episode: int) -> Iterator[dict[str, Any]]:
    """Drive one episode of ``policy``; yield ``info`` after the reset and after each step.

    The episode's SUMO seed is :func:`~lanesim.seeds.episode_seed` of the pair; the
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


def run_episode(env: HighwayEnv, policy, seed: int, episode: int,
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


@dataclass
class ScoredFrame:
    """One decision's frame, what was detected on it and how well."""

    index: int
    episode: int
    time_s: float
    road_id: str
    frame: np.ndarray
    monitor: LaneMonitor  # holding this frame's detection, truth and score


def scenario_frames(scenario: str, frames: int, agent: str = "sumo", seed: int = 0,
                    augment: str = "none", tolerance_m: float = 0.5) -> Iterator[ScoredFrame]:
    """Drive ``scenario`` and yield ``frames`` scored decisions (episodes restart as needed).

    Detection runs beside the agent, not inside its observation, so any agent
    (a DQN trained without the detection features too) can drive.
    """
    from lanesim.augment import preset
    from lanesim.lanes.score import ScoreConfig
    from lanesim.registry import agent_overrides, ego_driver_for, make_agent
    from lanesim.render import RenderOptions

    scoring = ScoreConfig(tolerance_m=tolerance_m)
    env = HighwayEnv(scenario, ego_driver=ego_driver_for(agent), overrides=agent_overrides(agent),
                     render_options=RenderOptions(augment=preset(augment, seed)))
    try:
        policy = make_agent(agent, env.observation_space)
        monitor = LaneMonitor(env.network, env.renderer, scoring=scoring)
        index, episode = 0, 0
        while index < frames:
            for info in decisions(env, policy, seed, episode):
                ego = env.ego_state
                frame = env.frame()
                monitor.observe(frame, ego)
                yield ScoredFrame(index, episode, float(info["time_s"]), ego.road_id, frame,
                                  monitor)
                index += 1
                if index == frames:
                    return
            episode += 1
    finally:
        env.close()


def error_row(scenario: str, agent: str, seed: int, episode: int, message: str) -> dict[str, Any]:
    """The row of an episode that raised: its key, ``reason=error`` and the message."""
    from lanesim.sumo import sumo_version

    row: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    row.update({"scenario": scenario, "agent": agent, "seed": seed, "episode": episode,
                "reason": "error", "sumo_seed": episode_seed(seed, episode),
                "sumo_version": sumo_version(), "lanesim_version": lanesim.__version__,
                "message": " ".join(message.split())})  # one line: CSV readers thank us
    return row


def row_key(row: dict[str, Any]) -> tuple[str, str, int, int]:
    return (row["scenario"], row["agent"], int(row["seed"]), int(row["episode"]))


class EpisodeLog:
    """``episodes.csv``: one row per finished episode, appended and flushed at once."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def rows(self) -> list[dict[str, str]]:
        if not self.path.exists():
            return []
        with self.path.open(newline="") as f:
            return list(csv.DictReader(f))

    def done_keys(self, count_errors: bool = True) -> set[tuple]:
        """Keys of the rows written; without ``count_errors``, of those that did not fail.
        A file with other columns than this lanesim writes is refused (see
        :meth:`check_columns`): both resuming commands ask this first."""
        self.check_columns()
        return {row_key(r) for r in self.rows() if count_errors or r["reason"] != "error"}

    def check_columns(self) -> None:
        """Refuse to add to a file whose header is not :data:`COLUMNS` (written by a
        lanesim with other KPI or reward columns): appended rows would land under the
        wrong names."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return
        with self.path.open(newline="") as f:
            header = next(csv.reader(f), [])
        if header != COLUMNS:
            missing = [c for c in COLUMNS if c not in header]
            extra = [c for c in header if c not in _COLUMN_SET]
            what = "; ".join(part for part in (
                f"lacks {', '.join(missing)}" if missing else "",
                f"has {', '.join(extra)}" if extra else "",
                "" if missing or extra else "orders them differently") if part)
            raise LanesimError(str(self.path), f"written with other columns ({what})",
                               "write to a fresh --out folder")

    def repair(self) -> int:
        """Cut a half-written last line (a kill mid-write); return the bytes dropped."""
        if not self.path.exists():
            return 0
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return 0
        keep = data.rfind(b"\n") + 1
        with self.path.open("r+b") as f:
            f.truncate(keep)
            f.flush()
            os.fsync(f.fileno())
        return len(data) - keep

    def drop(self, keys: set[tuple]) -> int:
        """Rewrite the file without the rows of ``keys`` (atomically); return how many went."""
        rows = self.rows()
        kept = [r for r in rows if row_key(r) not in keys]
        if len(kept) == len(rows):
            return 0
        with atomic_open(self.path, "w", newline="") as f:
            # These rows were read back from the file: a column an older lanesim wrote
            # and this one no longer has is left out of the rewrite, by name.
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows({k: r.get(k, "") for k in COLUMNS} for r in kept)
        return len(rows) - len(kept)

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        """Write ``rows`` and flush them to disk; a row with a column that is not in
        :data:`COLUMNS` raises ValueError before anything is written."""
        rows = list(rows)
        for row in rows:
            unknown = [key for key in row if key not in _COLUMN_SET]
            if unknown:
                raise ValueError(f"episodes.csv has no column for {', '.join(unknown)} "
                                 "(add it to lanesim.runner.COLUMNS)")
        self.check_columns()
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            if new:
                writer.writeheader()
            for row in rows:
                writer.writerow(row)
            f.flush()
            os.fsync(f.fileno())


def write_video(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """Write RGB frames as an MP4 (H.264 via imageio-ffmpeg), or a GIF if asked."""
    import imageio.v2 as imageio

    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, frames, duration=1.0 / fps, loop=0)
        else:
            with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                    macro_block_size=16, format="FFMPEG") as writer:
                for frame in frames:
                    writer.append_data(frame)
    return path
