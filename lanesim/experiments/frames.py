"""Scored lane-detection frames from a driven scenario (``lanesim detect``, the lane
benchmark): any agent drives, detection runs beside it and is scored against the
network's true lane geometry.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from lanesim.agents.registry import agent_overrides, ego_driver_for, make_agent
from lanesim.env.episode import decisions
from lanesim.env.lanesim_env import LanesimEnv
from lanesim.observe.augment import preset
from lanesim.observe.lanes.monitor import LaneMonitor
from lanesim.observe.lanes.score import ScoreConfig
from lanesim.observe.render import RenderOptions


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
    scoring = ScoreConfig(tolerance_m=tolerance_m)
    env = LanesimEnv(scenario, ego_driver=ego_driver_for(agent), overrides=agent_overrides(agent),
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
