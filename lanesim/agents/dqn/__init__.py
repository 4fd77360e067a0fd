"""Deep Q-learning for the ego, read in this order (CleanRL's shape, in files):

:mod:`~lanesim.agents.dqn.config` (every hyperparameter, no torch) →
:mod:`~lanesim.agents.dqn.networks` → :mod:`~lanesim.agents.dqn.learner` (Double DQN
update) → :mod:`~lanesim.agents.dqn.replay` → :mod:`~lanesim.agents.dqn.train` (the
loop). Beside them: :mod:`~lanesim.agents.dqn.envs` (the envs a run drives),
:mod:`~lanesim.agents.dqn.pipeline` (the learner inline or in its own thread),
:mod:`~lanesim.agents.dqn.training` (a run's bookkeeping),
:mod:`~lanesim.agents.dqn.limits` (what a run may ask of the machine),
:mod:`~lanesim.agents.dqn.stopping` (Ctrl-C and SIGTERM stop at a step, saved),
:mod:`~lanesim.agents.dqn.checkpoint` (checkpoints as data),
:mod:`~lanesim.agents.dqn.policy` (the greedy policy batches run) and
:mod:`~lanesim.agents.dqn.distributed` (Ape-X-style training on Ray).
"""
