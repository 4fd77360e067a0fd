"""Agents by name, for the CLI and the batch runner.

Specs: ``sumo``, ``keep_lane``, ``random``, ``dqn`` (the bundled checkpoint) and
``dqn:<checkpoint>``. The ``agents`` package is imported only when an agent is
made, so ``import lanesim`` never needs torch.
"""

from __future__ import annotations

import importlib

from lanesim.errors import LanesimError

#: name → ("module:factory", who drives the ego). The dqn factory takes the text
#: after "dqn:" (or None for the bundled model) and the env's observation space.
AGENTS = {
    "sumo": ("agents.baselines:SumoDriver", "sumo"),
    "keep_lane": ("agents.baselines:KeepLane", "sumo_keep_lane"),
    "random": ("agents.baselines:RandomPolicy", "agent"),
    "dqn": ("agents.dqn:load_policy", "agent"),
}


def agent_names() -> list[str]:
    return sorted(AGENTS)


def parse_spec(spec: str) -> tuple[str, str | None]:
    name, _, arg = spec.partition(":")
    if name not in AGENTS:
        raise LanesimError(f"agent '{spec}'", "unknown agent",
                           f"use one of {', '.join(agent_names())} (dqn:CHECKPOINT)")
    if arg and name != "dqn":
        raise LanesimError(f"agent '{spec}'", f"agent '{name}' takes no argument",
                           f"write just '{name}'")
    return name, arg or None


def ego_driver_for(spec: str) -> str:
    """Who drives the ego for this agent: 'agent', or one of SUMO's drivers."""
    return AGENTS[parse_spec(spec)[0]][1]


def make_agent(spec: str, observation_space=None):
    """A policy for ``spec``; learned agents check it against ``observation_space``."""
    name, arg = parse_spec(spec)
    module_name, _, factory_name = AGENTS[name][0].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        raise LanesimError(f"agent '{spec}'", f"cannot import {err.name}",
                           "install lanesim with its dependencies (torch for dqn)") from None
    factory = getattr(module, factory_name)
    if name == "dqn":
        return factory(arg, observation_space)
    agent = factory()
    agent.name = spec
    return agent
