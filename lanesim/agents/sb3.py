"""Stable-Baselines3 on many egos of one SUMO: SB3 ``VecEnv`` adapters.

- :class:`ManyEgoVecEnv` puts a :class:`~lanesim.env.vector.LanesimVectorEnv` (K spread
  egos, one SUMO) behind SB3's ``VecEnv`` interface, for ``DQN("MultiInputPolicy",
  ManyEgoVecEnv(K))`` and friends.
- :class:`ParameterSharingVecEnv` puts a PettingZoo env
  (:class:`~lanesim.env.parallel.LanesimParallelEnv`, N egos in the same traffic) behind
  it, one entry per agent, so one SB3 model learns from every agent's transitions
  (parameter sharing, as SuperSuit's ``pettingzoo_env_to_vec_env`` does).

SB3 expects a finished entry's next episode to start in the same step (the last
observation in ``infos[i]["terminal_observation"]``, ``"TimeLimit.truncated"`` for a
time limit). A lanesim ego's next episode starts only after SUMO's next step (the ego
is inserted afresh), so for that one step the entry shows the "no ego" observation:
zeros, reward 0, not done — SuperSuit's *black death* convention for agents that are
not there. With the parameter-sharing env an agent whose episode ended shows zeros
until the whole group's has, then the PettingZoo env is reset.

SB3 is not a dependency of lanesim (the ``dev`` extra brings it); this module imports
it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from lanesim.env.parallel import LanesimParallelEnv
from lanesim.env.vector import LanesimVectorEnv


def _zeros(space) -> dict[str, np.ndarray]:
    return {key: np.zeros(sub.shape, sub.dtype) for key, sub in space.spaces.items()}


def _entry(obs: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    return {key: np.array(value[i]) for key, value in obs.items()}


class _LanesimVecEnv(VecEnv):
    """What both adapters share: no wrappers, attributes read from the lanesim env."""

    def _target(self):
        raise NotImplementedError

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self._target(), attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self._target(), attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        method = getattr(self._target(), method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _first_seed(self) -> int | None:
        seeds = [s for s in self._seeds if s is not None]
        self._reset_seeds()
        return seeds[0] if seeds else None


class ManyEgoVecEnv(_LanesimVecEnv):
    """K spread egos of one SUMO as an SB3 ``VecEnv`` (see the module doc).

    ``num_envs`` and the keyword arguments are :class:`LanesimVectorEnv`'s; or pass a
    ready ``venv``.
    """

    def __init__(self, num_envs: int = 1, scenario: str = "highway3/dense", *,
                 venv: LanesimVectorEnv | None = None, **kwargs: Any) -> None:
        self.venv = venv or LanesimVectorEnv(num_envs, scenario, **kwargs)
        super().__init__(self.venv.num_envs, self.venv.single_observation_space,
                         self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    def _target(self):
        return self.venv

    def reset(self):
        obs, _ = self.venv.reset(seed=self._first_seed())
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, vector_infos = self.venv.step(self._actions)
        dones = terminated | truncated
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        blank = _zeros(self.observation_space)
        for i in range(self.num_envs):
            if dones[i]:
                infos[i]["terminal_observation"] = _entry(obs, i)
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                reasons = vector_infos.get("reason")
                if reasons is not None:
                    infos[i]["reason"] = reasons[i]
            if dones[i] or vector_infos.get("respawning", np.zeros(self.num_envs))[i]:
                for key in obs:
                    obs[key][i] = blank[key]  # no ego until SUMO inserts the next one
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()


class ParameterSharingVecEnv(_LanesimVecEnv):
    """The agents of a :class:`LanesimParallelEnv` as the entries of an SB3 ``VecEnv``
    (see the module doc); ``parallel`` or the keyword arguments of the env."""

    def __init__(self, parallel: LanesimParallelEnv | None = None, **kwargs: Any) -> None:
        self.parallel = parallel or LanesimParallelEnv(**kwargs)
        agents = self.parallel.possible_agents
        self.agents = list(agents)
        super().__init__(len(agents), self.parallel.observation_space(agents[0]),
                         self.parallel.action_space(agents[0]))
        self._actions: np.ndarray | None = None
        self._blank = _zeros(self.observation_space)

    def _target(self):
        return self.parallel

    def _batch(self, per_agent: dict[str, dict]) -> dict[str, np.ndarray]:
        return {key: np.stack([per_agent.get(a, self._blank)[key] for a in self.agents])
                for key in self._blank}

    def reset(self):
        obs, _ = self.parallel.reset(seed=self._first_seed())
        return self._batch(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        live = list(self.parallel.agents)
        actions = {a: int(self._actions[i]) for i, a in enumerate(self.agents) if a in live}
        obs, rewards, terminated, truncated, _ = self.parallel.step(actions)
        n = self.num_envs
        reward = np.zeros(n, np.float32)
        dones = np.zeros(n, bool)
        infos: list[dict] = [{} for _ in range(n)]
        for i, agent in enumerate(self.agents):
            if agent not in obs:
                continue  # left earlier: black death until the group's episode ends
            reward[i] = rewards[agent]
            if terminated[agent] or truncated[agent]:
                dones[i] = True
                infos[i]["terminal_observation"] = obs.pop(agent)
                infos[i]["TimeLimit.truncated"] = bool(truncated[agent]
                                                       and not terminated[agent])
        if not self.parallel.agents:  # every agent's episode ended: a new group episode
            obs, _ = self.parallel.reset()
        return self._batch(obs), reward, dones, infos

    def close(self) -> None:
        self.parallel.close()
