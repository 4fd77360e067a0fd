"""The recipes of the bundled models: the exact configs ``scripts/train_bundled.py``
trains ``dqn`` and ``dqn_safe`` with, and the base the training studies vary.

:data:`GUARDED` is ``dqn``: highway3/dense with SUMO's guard on (safety ``sumo``),
sensor + ego inputs, the compact network (revision 1), 2 parallel envs, 150k steps,
training seed 7. :data:`SAFE` is ``dqn_safe``'s second stage: from ``dqn``'s weights,
150k more steps with SUMO's guard off (safety ``none``) behind the agent's own safety
layer, 3-step returns. :data:`GROUP` is :data:`GUARDED` trained on a group of four egos
driving together in one SUMO (``lanesim train --egos 4``: one network, every ego's
transitions in one replay memory); it is not bundled. :data:`SAFE_ALONE` is
:data:`SAFE` with the safety layer also taught to the network (``mask_loss``: each
replayed state's masked actions are pushed a margin below its best safe one), so that
the network alone drives safely; one env in this process; it is not
bundled (``docs/results/dqn-safe-alone.md``). :data:`SAFE_TAUGHT` is :data:`SAFE_ALONE`
also taught a demonstrator: in each replayed state the action a keep-left rule picks
among those the layer allows (``teacher = "keep_left"``), with a margin of 1 (ahead of
0.1 at each of 3 training seeds; ``docs/results/dqn-safe-alone.md``); it is not
bundled. :data:`SPREAD` is :data:`GUARDED` trained on four spread egos of one SUMO
(``--vector-env egos``: one process, no env workers; ``docs/results/dqn-retrain.md``);
it is not bundled.

:data:`ABLATION` is the component ablation (``studies/dqn_ablation.py``,
``docs/results/dqn-ablation.md``): :data:`GUARDED` with one env in this process (so two
trainings share the 2 cores, one each) as the base, and the base with one part changed:
prioritised replay, 3-step returns, the kinematics table as a set
(:class:`~lanesim.agents.dqn.networks.SetEncoder`) fused with the sensor branch, or
four times the training steps.
"""

from __future__ import annotations

import dataclasses

from lanesim.agents.dqn.config import DQNConfig

GUARDED = DQNConfig(
    scenario="highway3/dense", obs="sensor", arch="compact", total_steps=150_000,
    num_envs=2, seed=7, buffer_size=100_000, learning_starts=5_000,
    train_frequency=4, batch_size=32, gamma=0.99, learning_rate=2.5e-4,
    target_update_steps=2_000, epsilon_start=1.0, epsilon_end=0.05,
    epsilon_fraction=0.4, checkpoint_every=10_000, test_episodes=2, safety="sumo",
    net_version=1, learner_lag=0)  # as trained: revision 1, updates between env steps
SAFE = dataclasses.replace(
    GUARDED, total_steps=150_000, safety="none", shield=True, n_step=3,
    epsilon_start=0.2, epsilon_end=0.02, epsilon_fraction=0.3, checkpoint_every=25_000)
SAFE_ALONE = dataclasses.replace(SAFE, num_envs=1, mask_loss=1.0, mask_margin=0.1)
SAFE_TAUGHT = dataclasses.replace(SAFE_ALONE, teacher="keep_left", mask_margin=1.0)
GROUP = dataclasses.replace(GUARDED, num_envs=4, vector_env="egos", placement="together")
SPREAD = dataclasses.replace(GUARDED, num_envs=4, vector_env="egos", placement="spread",
                             checkpoint_every=50_000)

ABLATION_BASE = dataclasses.replace(GUARDED, num_envs=1)
ABLATION = {
    "base": ABLATION_BASE,
    "per": dataclasses.replace(ABLATION_BASE, per=True),
    "nstep3": dataclasses.replace(ABLATION_BASE, n_step=3),
    "deepset": dataclasses.replace(ABLATION_BASE, obs="sensor+kinematics",
                                   kinematics_encoder="deepset"),
    # the base with four times the steps (and the same exploration schedule, stretched)
    "long": dataclasses.replace(ABLATION_BASE, total_steps=600_000, checkpoint_every=50_000),
}
