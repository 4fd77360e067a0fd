"""The DQN's hyperparameters: :class:`DQNConfig`, with the rules of every field.

Part 1 of :mod:`lanesim.agents.dqn.train`, kept apart because it needs no torch: ``lanesim
train`` derives its flags (names, types, help, choices) from these fields, as
CleanRL derives its command line from its ``Args`` dataclass, and ``lanesim
--help`` must not wait for torch to import. The fields are
:func:`lanesim.core.config.option` s, so a config made in Python, from the command
line or from a checkpoint's saved dict is checked by the same rules as a
scenario file, and a bad value is one line naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass

from lanesim.core.config import check, not_allowed, option

OBS_KINDS = ("image", "sensor", "both", "kinematics", "image+kinematics",
             "sensor+kinematics", "both+kinematics")
#: Each ``obs`` kind's observation parts (the ego vector comes with all of them).
OBS_PARTS = {"image": ("image",), "sensor": ("sensor",), "both": ("image", "sensor"),
             "kinematics": ("kinematics",), "image+kinematics": ("image", "kinematics"),
             "sensor+kinematics": ("sensor", "kinematics"),
             "both+kinematics": ("image", "sensor", "kinematics")}
KINEMATICS_ENCODERS = ("flat", "deepset")
COMPACT_VERSIONS = (1, 2)


@dataclass
class DQNConfig:
    """Hyperparameters of one training run."""

    scenario: str = option("highway3/dense", doc="scenario the agent trains on (bundled name "
                           "or TOML path)")
    obs: str = option("both", choices=OBS_KINDS, doc="inputs: 'image', 'sensor' or 'both' "
                      "(plus the ego vector), or 'kinematics' (highway-env's table of the "
                      "nearest vehicles, plus the ego vector); '...+kinematics' fuses the "
                      "kinematics branch with the image and/or sensor branches")
    arch: str = option("compact", choices=("nature", "compact"), doc="network: 'nature' "
                       "(Nature-DQN conv + LSTM 512) or 'compact' (CPU-friendly)")
    dueling: bool = option(False, doc="dueling value/advantage head")
    kinematics_encoder: str = option("flat", choices=KINEMATICS_ENCODERS, doc="the "
                                     "kinematics branch: 'flat' (the table flattened "
                                     "into one dense layer) or 'deepset' (experimental: "
                                     "one MLP per present vehicle, mean and max pooled, "
                                     "then a dense layer; any order and count of "
                                     "vehicles; needs 'presence' as the first feature)")
    total_steps: int = option(200_000, min=1, doc="environment steps (decisions) to train "
                              "for, over all envs")
    num_envs: int = option(1, min=1, doc="parallel environments (see vector_env)")
    vector_env: str = option("processes", choices=("processes", "egos"), doc="how parallel "
                             "envs run: 'processes' (one env per worker process, "
                             "AsyncVectorEnv) or 'egos' (num_envs spread egos in one SUMO in "
                             "this process, lanesim.env.vector; the road must fit them)")
    placement: str = option("spread", choices=("spread", "together"), doc="with vector_env "
                            "'egos': 'spread' (independent episodes, for throughput) or "
                            "'together' (one group in the same traffic: multi-agent "
                            "training, one network shared by the egos, each ego's "
                            "transitions in the one replay memory)")
    seed: int = option(0, min=0, doc="seeds torch, numpy, exploration and the environments")
    buffer_size: int = option(100_000, min="batch_size", doc="replay memory capacity in "
                              "transitions")
    learning_starts: int = option(5_000, min=0, doc="Observing phase: random steps before the "
                                  "first update")
    train_frequency: int = option(4, min=1, doc="env steps per gradient update")
    batch_size: int = option(32, min=1, doc="transitions per gradient update")
    gamma: float = option(0.99, min=0.0, min_open=True, max=1.0, doc="discount factor")
    n_step: int = option(1, min=1, max=20, doc="rewards summed per replayed transition before "
                         "bootstrapping (n-step returns); a crash ends the sum, a time limit "
                         "bootstraps from where it stopped")
    per: bool = option(False, doc="prioritised replay (experimental; Schaul et al. 2016, "
                       "proportional): transitions drawn with probability ∝ (|TD error| + "
                       "per_eps)^per_alpha, updates weighted by importance sampling; needs "
                       "learner_lag 0")
    per_alpha: float = option(0.6, min=0.0, max=1.0, doc="prioritised replay: how much the "
                              "priorities count (0: uniform)")
    per_beta_start: float = option(0.4, min=0.0, max=1.0, doc="prioritised replay: the "
                                   "importance-sampling exponent at the first update, "
                                   "raised linearly to 1 at total_steps")
    per_eps: float = option(1e-6, min=0.0, min_open=True, doc="prioritised replay: added "
                            "to |TD error| so that no transition's priority is 0")
    learning_rate: float = option(2.5e-4, min=0.0, doc="Adam learning rate")
    adam_eps: float = option(1.5e-4, min=0.0, doc="Adam epsilon (the original preset uses the "
                             "original design's 1e-2)")
    target_update_steps: int = option(2_000, min=1, doc="env steps between target-network "
                                      "copies")
    epsilon_start: float = option(1.0, min=0.0, max=1.0, doc="exploration rate at the start of "
                                  "training")
    epsilon_end: float = option(0.1, min=0.0, max="epsilon_start", doc="exploration rate at the "
                                "end of the schedule")
    epsilon_fraction: float = option(0.4, min=0.0, min_open=True, max=1.0, doc="fraction of "
                                     "total_steps over which ε falls linearly")
    max_grad_norm: float = option(10.0, min=0.0, min_open=True, doc="gradient clipping (L2 "
                                  "norm)")
    checkpoint_every: int = option(10_000, min=1, doc="env steps between checkpoints")
    test_episodes: int = option(2, min=0, doc="greedy episodes in the Testing phase")
    safety: str = option("sumo", choices=("sumo", "none"), doc="ego safety mode while "
                         "training ('sumo' or 'none')")
    shield: bool = option(False, doc="drive behind the agent's own safety layer "
                          "(lanesim.agents.shield): actions its sensor finds unsafe are masked, in "
                          "training and wherever the checkpoint drives; needs the sensor")
    mask_loss: float = option(0.0, min=0.0, doc="with shield: weight λ of a large-margin "
                              "loss (as DQfD's) added to the TD loss, which teaches the "
                              "network its safety layer's mask so that it drives safely "
                              "without the layer: in each replayed state every action the "
                              "layer masked pays max(0, Q(s,a) − max over safe a' of "
                              "Q(s,a') + mask_margin); 0: off")
    mask_margin: float = option(1.0, min=0.0, min_open=True, doc="mask_loss: how far (in "
                                "Q units) each masked action is pushed below the best safe "
                                "one")
    teacher: str = option("layer", choices=("layer", "keep_left"), doc="mask_loss: what "
                          "the loss teaches. 'layer': the layer's mask (what not to do). "
                          "'keep_left': that, and DQfD's margin towards the action a "
                          "keep-left rule picks among the allowed ones (left, else faster, "
                          "else idle, else slower; lanesim.agents.baselines."
                          "keep_left_actions), so the network also learns which safe "
                          "action drives fast")
    freeze_conv: bool = option(False, doc="keep the image convolutions fixed (transfer "
                               "learning)")
    net_version: int = option(2, choices=COMPACT_VERSIONS, doc="compact network revision: 1 "
                              "the original (16c8s4-32c4s2 convs, 256 wide), 2 leaner (8c4s4-"
                              "16c3s2 convs, 128 wide; 2-3x cheaper updates); checkpoints "
                              "without it are 1")
    learner_lag: int = option(0, min=0, max=10_000, doc="0: updates run between env steps; "
                              "N (8 was measured): they run in a thread while the envs step "
                              "in worker processes, and the envs act with weights N to N+3 "
                              "updates old (same replay ratio, same result every run; "
                              "lanesim.agents.dqn.pipeline)")
    torch_threads: int = option(1, min=0, doc="learner's torch threads; 0: the cores the env "
                                "processes leave free. 2 threads were 1.45x faster on an idle "
                                "2-core machine but 5-10x slower on a busy one")

    def __post_init__(self) -> None:
        check(self, "train")
        if self.shield and "sensor" not in OBS_PARTS[self.obs]:  # the layer reads the rays
            raise not_allowed("train", "shield", self.shield, "false unless obs has the "
                              "sensor (the safety layer reads the ray sensor)")
        if self.mask_loss and not self.shield:  # the loss is taught by the layer's mask
            raise not_allowed("train", "mask_loss", self.mask_loss, "0 unless shield is "
                              "on (the loss teaches the safety layer's mask)")
        if self.teacher != "layer" and not self.mask_loss:  # nothing would learn from it
            raise not_allowed("train", "teacher", self.teacher, "'layer' unless mask_loss "
                              "is on (the teacher labels the mask loss's actions)")
        if self.kinematics_encoder != "flat" and "kinematics" not in OBS_PARTS[self.obs]:
            raise not_allowed("train", "kinematics_encoder", self.kinematics_encoder,
                              "'flat' unless obs has 'kinematics' (it encodes that table)")
        if self.per and self.learner_lag:  # priorities change after each update, in order
            raise not_allowed("train", "per", self.per, "false unless learner_lag is 0 "
                              "(prioritised replay updates priorities between env steps)")


def original_preset(**changes) -> DQNConfig:
    """The original design's values: replay 100k, 50k observing, target every 10k, ..."""
    base = dict(arch="nature", buffer_size=100_000, learning_starts=50_000,
                target_update_steps=10_000, batch_size=32, gamma=0.99, learning_rate=2.5e-4,
                adam_eps=1e-2, epsilon_start=1.0, epsilon_end=0.1)
    base.update(changes)
    return DQNConfig(**base)
