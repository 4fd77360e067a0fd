"""Agents: what drives an ego. The registry names them (``sumo``, ``keep_lane``,
``random``, ``dqn``, ``dqn_safe``, ``dqn:PATH``, ``python:module:factory``); the
baselines and the DQN's safety layer live here, the DQN itself in
:mod:`lanesim.agents.dqn` (where torch is imported), and the Stable-Baselines3
adapters for many egos in :mod:`lanesim.agents.sb3`.
"""
