"""Agents: what drives an ego. The registry names them (``sumo``, ``keep_lane``,
``random``, ``dqn``, ``dqn_safe``, ``dqn:PATH``, ``module:factory``); the baselines
and the DQN's safety layer live here, the DQN itself in :mod:`lanesim.agents.dqn`
(the only place torch is imported).
"""
