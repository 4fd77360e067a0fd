"""Multi-agent driving as a PettingZoo ``ParallelEnv``: N egos in the same traffic.

:func:`parallel_env` (or :class:`LanesimParallelEnv`) hosts ``[egos] count`` egos
of one SUMO (``placement = "together"`` by default: a group that interacts and can
collide) as agents ``ego_0 … ego_{N-1}``. Every agent has the single-ego env's
observation and action spaces, and its own reward terms, KPI row and safety mode.
Agents act simultaneously; one SUMO step serves them all.

Per agent: ``terminated`` on its collision (a collision between two egos ends both
episodes and is counted for both) or arrival, ``truncated`` at the time limit or a
teleport; an agent whose episode ended leaves ``agents`` (PettingZoo does not revive
agents) and its ego leaves the road; the others drive on. The episode of the group
ends when every agent's has; ``reset(seed=s)`` restarts SUMO from the warmed-up
traffic of seed ``s``. ``render()`` (``render_mode="rgb_array"``) gives every live
ego's frame side by side. The last step of an agent's episode carries its KPI row in
``infos[agent]["kpi"]`` (with ``ego``, its index).
"""

from __future__ import annotations

import functools
from typing import Any

from pettingzoo import ParallelEnv

from lanesim.env.multi import ManyEgos


def parallel_env(scenario: str = "highway3/dense", **kwargs: Any) -> LanesimParallelEnv:
    """A :class:`LanesimParallelEnv` (PettingZoo's constructor convention)."""
    return LanesimParallelEnv(scenario, **kwargs)


class LanesimParallelEnv(ParallelEnv):
    """N egos of one SUMO as PettingZoo agents; see the module doc.

    ``count`` and ``placement`` override ``[egos]``; ``scenario``, ``overrides``,
    ``backend`` and ``ego_driver`` as for :class:`~lanesim.env.lanesim_env.LanesimEnv`.
    """

    metadata = {"name": "lanesim_parallel_v0", "render_modes": ["rgb_array"],
                "is_parallelizable": True}

    def __init__(self, scenario: str = "highway3/dense", *, count: int | None = None,
                 placement: str | None = "together", overrides: dict | None = None,
                 backend: str = "auto", ego_driver: str = "agent",
                 render_mode: str | None = None) -> None:
        self.egos = ManyEgos(scenario, count=count, placement=placement,
                             overrides=overrides, backend=backend, ego_driver=ego_driver)
        self.possible_agents = list(self.egos.ids)
        self.agents: list[str] = []
        self.render_mode = render_mode
        self._index = {ego: i for i, ego in enumerate(self.possible_agents)}

    @functools.cache  # noqa: B019 - PettingZoo wants the same object
    def observation_space(self, agent: str):
        return self.egos.observation_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str):
        return self.egos.action_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        results = self.egos.reset(seed)
        self.agents = list(self.possible_agents)
        observations = {ego: obs for ego, (obs, _) in results.items()}
        infos = {ego: info for ego, (_, info) in results.items()}
        return observations, infos

    def step(self, actions: dict[str, int]):
        results = self.egos.step({ego: actions[ego] for ego in self.agents})
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for ego, (obs, reward, terminated, truncated, info) in results.items():
            observations[ego], rewards[ego] = obs, reward
            terminations[ego], truncations[ego] = bool(terminated), bool(truncated)
            if "kpi" in info:
                info["kpi"] = {**info["kpi"], "ego": self._index[ego]}
            infos[ego] = info
        for ego in list(self.agents):
            if terminations[ego] or truncations[ego]:
                self.egos.park(ego)
        self.agents = [ego for ego in self.agents
                       if not (terminations[ego] or truncations[ego])]
        return observations, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode != "rgb_array" or not self.agents:
            return None
        return self.egos.group_frame()

    def close(self) -> None:
        self.egos.close()
