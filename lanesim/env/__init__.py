"""The Gymnasium environment, its actions, rewards and KPIs, and the one episode loop.

:class:`~lanesim.env.lanesim_env.LanesimEnv` is the env (its docstring is the spec;
registered as ``lanesim/Highway-v0`` and friends). :mod:`~lanesim.env.policy` defines
the :class:`~lanesim.env.policy.Policy` protocol the episode loop
(:mod:`~lanesim.env.episode`) drives, so every agent above this layer implements it.
"""

from lanesim.env.actions import Action
from lanesim.env.lanesim_env import LanesimEnv
from lanesim.env.policy import Policy

__all__ = ["Action", "LanesimEnv", "Policy"]
