"""A Gymnasium vector env in one process: K egos in one SUMO, no worker processes.

``gymnasium.make_vec("lanesim/Highway-v0", num_envs=K)`` (the env's registered
``vector_entry_point``; ``vectorization_mode="vector_entry_point"`` says so
explicitly) returns a :class:`LanesimVectorEnv`: sub-env ``i`` is ego ``ego_i`` of
one :class:`~lanesim.env.multi.ManyEgos` simulation, placed ``spread`` by default so
the sub-envs are statistically independent episodes. One SUMO step serves all K.

Each sub-env has the single env's observation and action spaces
(``single_observation_space``, ``single_action_space``); the batched spaces stack
them. Autoreset follows Gymnasium 1.x's ``AutoresetMode.NEXT_STEP``: when a sub-env's
episode ends, its ego is taken off and SUMO inserts it afresh at a free place in the
same traffic during the next step, whose result for that sub-env is the new
episode's first observation (its action is ignored; reward 0; ``infos["respawned"]``).
In the rare case that SUMO finds no room where it was to come in, it is placed
elsewhere and the step returns the sub-env's last observation again with
``infos["respawning"]`` (reward 0, its action ignored) until it is on the road.
``reset(seed=s)`` restarts SUMO from the warmed-up traffic of seed ``s``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from lanesim.env.multi import ManyEgos

_SCALARS = (int, float, bool)


def batch_infos(infos: list[dict]) -> dict[str, Any]:
    """The sub-envs' info dicts as one, the layout Gymnasium's ``VectorEnv._add_info``
    builds one sub-env at a time (per key an array over the sub-envs, typed by the first
    sub-env that has it, and a ``_key`` mask of those that have it; dicts recursively;
    ``final_obs`` an object array), built in one pass per key."""
    n = len(infos)
    columns: dict[str, list[tuple[int, Any]]] = {}
    for i, info in enumerate(infos):
        for key, value in info.items():
            column = columns.get(key)
            if column is None:
                columns[key] = [(i, value)]
            else:
                column.append((i, value))
    out: dict[str, Any] = {}
    for key, items in columns.items():
        first = items[0][1]
        everyone = len(items) == n
        kind = type(first)
        if key != "final_obs" and isinstance(first, dict):
            subs: list[dict] = [{} for _ in range(n)]
            for i, value in items:
                subs[i] = value
            array = batch_infos(subs)
        elif everyone and key != "final_obs" and isinstance(first, np.ndarray):
            # every sub-env has it (the usual case): one array from the values in order
            array = np.stack([value for _, value in items]).astype(first.dtype, copy=False)
        elif everyone and key != "final_obs" and (kind in _SCALARS
                                                  or isinstance(first, np.number)):
            array = np.array([value for _, value in items], dtype=kind)
        else:
            if key == "final_obs":
                array = np.full(n, fill_value=None, dtype=object)
            elif kind in _SCALARS or isinstance(first, np.number):
                array = np.zeros(n, dtype=kind)
            elif isinstance(first, np.ndarray):
                array = np.zeros((n, *first.shape), dtype=first.dtype)
            else:
                array = np.full(n, fill_value=None, dtype=object)
            for i, value in items:
                array[i] = value
        if everyone:
            mask = np.ones(n, dtype=np.bool_)
        else:
            mask = np.zeros(n, dtype=np.bool_)
            mask[[i for i, _ in items]] = True
        out[key], out[f"_{key}"] = array, mask
    return out


class LanesimVectorEnv(VectorEnv):
    """``num_envs`` egos of one SUMO as a Gymnasium vector env (see the module doc).

    ``scenario``, ``overrides``, ``backend`` and ``ego_driver`` as for
    :class:`~lanesim.env.lanesim_env.LanesimEnv`; ``placement`` overrides
    ``[egos] placement`` (default ``"spread"``).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, num_envs: int = 1, scenario: str = "highway3/dense", *,
                 placement: str = "spread", overrides: dict | None = None,
                 backend: str = "auto", ego_driver: str = "agent",
                 render_mode: str | None = None) -> None:
        self.egos = ManyEgos(scenario, count=num_envs, placement=placement,
                             overrides=overrides, backend=backend, ego_driver=ego_driver)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.single_observation_space = self.egos.observation_space
        self.single_action_space = self.egos.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._last: list[dict] = []

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, list | tuple):  # one simulation: the first seed is its seed
            seed = seed[0] if seed else None
        results = self.egos.reset(seed)
        self._last = [results[ego][0] for ego in self.egos.ids]
        return self._stack(self._last), batch_infos([results[ego][1] for ego in self.egos.ids])

    def step(self, actions):
        actions = np.asarray(actions).reshape(self.num_envs)
        ids = self.egos.ids
        live = set(self.egos.live)
        results = self.egos.step({ego: int(actions[i]) for i, ego in enumerate(ids)
                                  if ego in live})
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        terminations = np.zeros(self.num_envs, dtype=bool)
        truncations = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = []
        for i, ego in enumerate(ids):
            if ego in results:
                obs, rewards[i], terminations[i], truncations[i], info = results[ego]
                self._last[i] = obs
            else:  # still waiting for SUMO to insert it: any action will do
                info = {"respawning": True,
                        "action_mask": np.ones(self.single_action_space.n, np.int8)}
            infos.append(info)
            if terminations[i] or truncations[i]:
                self.egos.respawn(ego)
        return (self._stack(self._last), rewards, terminations, truncations,
                batch_infos(infos))

    def _stack(self, observations: list[dict]) -> dict[str, np.ndarray]:
        return {key: np.stack([obs[key] for obs in observations])
                for key in self.single_observation_space.spaces}

    def render(self):
        """Every ego's frame side by side (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            return None
        return self.egos.group_frame()

    def close_extras(self, **kwargs: Any) -> None:
        self.egos.close()
