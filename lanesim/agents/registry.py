"""Agents by name, for the CLI and the batch runner.

Specs: ``sumo``, ``keep_lane``, ``random``, ``dqn`` (the bundled checkpoint),
``dqn_safe`` (the bundled model trained without SUMO's guard, behind its own
safety layer), ``dqn:<checkpoint>``, ``dqn_nolayer`` / ``dqn_nolayer:<checkpoint>``
(the network of ``dqn_safe`` / of a checkpoint without the safety layer it was trained
behind: what the network alone has learned), and ``python:<module>:<factory>`` for a
user's own policy.
The DQN (:mod:`lanesim.agents.dqn`) is imported only when a DQN agent is made, so
the other agents never load torch.

A user's policy (``python:my_pkg.policies:Cautious``) is an importable module and
a callable in it; ``factory(observation_space)`` returns an object with
``act(obs, info) -> int`` and ``reset(seed)`` (:class:`lanesim.env.policy.Policy`). A
``ego_driver`` attribute on the factory (default ``"agent"``) says who drives the
ego. Batch workers are separate processes, so the module must be importable
there too (installed, or on ``PYTHONPATH``).
"""

from __future__ import annotations

import importlib

from lanesim.core.errors import LanesimError

#: name → ("module:factory", who drives the ego). The dqn factory takes the text
#: after "dqn:" (or None for the bundled model) and the env's observation space.
AGENTS = {
    "sumo": ("lanesim.agents.baselines:SumoDriver", "sumo"),
    "keep_lane": ("lanesim.agents.baselines:KeepLane", "sumo_keep_lane"),
    "random": ("lanesim.agents.baselines:RandomPolicy", "agent"),
    "dqn": ("lanesim.agents.dqn.policy:load_policy", "agent"),
    "dqn_safe": ("lanesim.agents.dqn.policy:load_safe_policy", "agent"),
    "dqn_nolayer": ("lanesim.agents.dqn.policy:load_nolayer_policy", "agent"),
}
#: Agents that are DQN checkpoints (their env needs the checkpoint's observation).
CHECKPOINT_AGENTS = ("dqn", "dqn_safe", "dqn_nolayer")
#: The checkpoint agents that take a checkpoint's path after a colon.
PATH_AGENTS = ("dqn", "dqn_nolayer")


#: The prefix of user-defined policies: ``python:<module>:<factory>``.
USER_PREFIX = "python"


def agent_names() -> list[str]:
    return sorted(AGENTS)


def agent_forms() -> str:
    """Every way to name an agent, for help texts: the names, dqn:CHECKPOINT, python:..."""
    return ", ".join([*agent_names(), "dqn:CHECKPOINT", "dqn_nolayer:CHECKPOINT",
                      f"{USER_PREFIX}:MODULE:FACTORY"])


def parse_spec(spec: str) -> tuple[str, str | None]:
    name, _, arg = spec.partition(":")
    if name == USER_PREFIX:
        module, sep, factory = arg.rpartition(":")
        if not (sep and module and factory):
            raise LanesimError(f"agent '{spec}'", "a user policy needs a module and a factory",
                               "write python:MODULE:FACTORY, e.g. python:my_policies:Cautious")
        return name, arg
    if name not in AGENTS:
        raise LanesimError(f"agent '{spec}'", "unknown agent",
                           f"use one of {', '.join(agent_names())} (dqn:CHECKPOINT, "
                           "dqn_nolayer:CHECKPOINT, python:MODULE:FACTORY)")
    if arg and name not in PATH_AGENTS:
        raise LanesimError(f"agent '{spec}'", f"agent '{name}' takes no argument",
                           f"write just '{name}'")
    return name, arg or None


def ego_driver_for(spec: str) -> str:
    """Who drives the ego for this agent: 'agent', or one of SUMO's drivers."""
    name, arg = parse_spec(spec)
    if name == USER_PREFIX:
        return getattr(_user_factory(spec, arg), "ego_driver", "agent")
    return AGENTS[name][1]


def _user_factory(spec: str, target: str):
    module_name, _, factory_name = target.rpartition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # a user's module may fail in any way while importing
        raise LanesimError(f"agent '{spec}'", f"cannot import module '{module_name}': {err}",
                           "install it or put its folder on PYTHONPATH (workers import "
                           "it too)") from None
    factory = getattr(module, factory_name, None)
    if not callable(factory):
        raise LanesimError(f"agent '{spec}'",
                           f"module '{module_name}' has no callable '{factory_name}'",
                           "name a class or function that returns a policy")
    return factory


def agent_overrides(spec: str) -> dict:
    """Scenario overrides an agent needs (a DQN: the observation it was trained on)."""
    name, arg = parse_spec(spec)
    if name not in CHECKPOINT_AGENTS:
        return {}
    from lanesim.agents.dqn.policy import policy_overrides  # torch: only when a DQN is asked for

    return policy_overrides(arg, bundled=name)


def make_agent(spec: str, observation_space=None):
    """A policy for ``spec``; learned agents check it against ``observation_space``."""
    name, arg = parse_spec(spec)
    if name == USER_PREFIX:
        try:
            agent = _user_factory(spec, arg)(observation_space)
        except LanesimError:
            raise
        except Exception as err:  # any callable may be named (python:json:loads)
            raise LanesimError(f"agent '{spec}'", f"the factory failed: {type(err).__name__}: "
                               f"{err}", "name a callable that takes the observation space "
                               "and returns a policy") from None
        if not (callable(getattr(agent, "act", None)) and callable(getattr(agent, "reset", None))):
            raise LanesimError(f"agent '{spec}'", "the factory's policy lacks act() or reset()",
                               "return an object with act(obs, info) -> int and reset(seed)")
        agent.name = spec
        return agent
    module_name, _, factory_name = AGENTS[name][0].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        raise LanesimError(f"agent '{spec}'", f"cannot import {err.name}",
                           "install lanesim with its dependencies (torch for dqn)") from None
    factory = getattr(module, factory_name)
    if name in CHECKPOINT_AGENTS:
        return factory(arg, observation_space)
    agent = factory()
    agent.name = spec
    return agent
