"""Teaching the network its safety layer (``mask_loss``) and driving it without the
layer (``dqn_nolayer``): the loss by hand, the masks the replay memory keeps in real
SUMO, a real (tiny) training run, the agent spelling and the refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.learner import demonstration_loss, mask_margin_loss
from lanesim.core.errors import LanesimError
from tests.refusals import refused
from tests.roads import short_highway3_scenario


def test_the_margin_loss_by_hand():
    q = torch.tensor([[1.0, 3.0, 2.5, 0.0, 5.0],
                      [4.0, 1.0, 1.0, 1.0, 1.0]], requires_grad=True)
    safe = torch.tensor([[False, True, True, False, False],  # best safe: 3.0
                         [True, True, True, True, True]])  # nothing masked: no loss
    loss = mask_margin_loss(q, safe, margin=1.0)
    # Row 0: max(0, 1 − 3 + 1) + max(0, 0 − 3 + 1) + max(0, 5 − 3 + 1) = 0 + 0 + 3.
    assert loss.item() == pytest.approx(3.0 / 2)
    loss.backward()
    # Only the masked actions that are not yet a margin below are pushed (down).
    assert q.grad.tolist() == [[0.0, 0.0, 0.0, 0.0, 0.5], [0.0] * 5]


def test_no_loss_once_every_masked_action_is_a_margin_below():
    q = torch.tensor([[2.0, 3.0, 0.5, 2.1, 1.0]])
    safe = torch.tensor([[False, True, False, False, True]])
    assert mask_margin_loss(q, safe, margin=1.0).item() == pytest.approx(0.1)  # 2.1 − 3 + 1
    assert mask_margin_loss(q, safe, margin=0.5).item() == 0.0


def test_the_demonstration_loss_by_hand():
    q = torch.tensor([[1.0, 3.0, 2.5, 0.0, 5.0],
                      [4.0, 1.0, 1.0, 1.0, 1.0]], requires_grad=True)
    taught = torch.tensor([1, 0])  # row 1: the taught action is a margin ahead already
    loss = demonstration_loss(q, taught, margin=1.0)
    # Row 0: max(1+1, 3, 2.5+1, 0+1, 5+1) − 3 = 3; row 1: max(4, 2, 2, 2, 2) − 4 = 0.
    assert loss.item() == pytest.approx(3.0 / 2)
    loss.backward()
    # The best other action is pushed down and the taught one up, by the same amount.
    assert q.grad.tolist() == [[0.0, -0.5, 0.0, 0.0, 0.5], [0.0] * 5]


def test_mask_loss_needs_the_layer_and_a_positive_margin():
    with pytest.raises(LanesimError, match="mask_loss = 1.0 is not allowed"):
        DQNConfig(obs="sensor", mask_loss=1.0)
    with pytest.raises(LanesimError, match="mask_loss"):
        DQNConfig(obs="sensor", shield=True, mask_loss=-1.0)
    with pytest.raises(LanesimError, match="mask_margin"):
        DQNConfig(obs="sensor", shield=True, mask_loss=1.0, mask_margin=0.0)


def test_the_keep_left_teacher_picks_left_else_faster_else_idle_else_slower():
    from lanesim.agents.baselines import keep_left_actions

    allowed = np.array([[1, 1, 1, 1, 1],   # left
                        [0, 1, 1, 1, 1],   # faster
                        [0, 1, 1, 0, 1],   # idle
                        [0, 0, 1, 0, 1],   # slower: right is never the rule's choice
                        [0, 0, 0, 0, 0]], bool)  # nothing allowed: slower
    assert keep_left_actions(allowed).tolist() == [0, 3, 1, 4, 4]
    assert keep_left_actions(allowed[1]) == 3  # one row


def test_the_teacher_needs_the_mask_loss():
    with pytest.raises(LanesimError, match="teacher = 'keep_left' is not allowed"):
        DQNConfig(obs="sensor", shield=True, teacher="keep_left")
    with pytest.raises(LanesimError, match="teacher"):
        DQNConfig(obs="sensor", shield=True, mask_loss=1.0, teacher="mpc")


@pytest.mark.sumo
def test_a_teacher_without_the_mask_loss_is_one_line_and_writes_nothing(run_cli, tmp_path):
    out = tmp_path / "run"
    result = run_cli("train", "highway3/dense", "--obs", "sensor", "--shield", "--safety",
                     "none", "--teacher", "keep_left", "--out", out)
    refused(result, "teacher = 'keep_left' is not allowed", "mask_loss")
    assert not out.exists()


@pytest.mark.sumo
def test_mask_loss_without_the_layer_is_one_line_and_writes_nothing(run_cli, tmp_path):
    out = tmp_path / "run"
    result = run_cli("train", "highway3/dense", "--obs", "sensor", "--mask-loss", "1",
                     "--out", out)
    refused(result, "mask_loss = 1.0 is not allowed", "shield")
    assert not out.exists()


def test_the_ray_backend_refuses_mask_loss_before_anything_starts(tmp_path):
    from lanesim.agents.dqn.distributed import DistributedConfig, train_distributed

    cfg = DQNConfig(obs="sensor", shield=True, safety="none", mask_loss=1.0)
    with pytest.raises(LanesimError, match="mask_loss"):
        train_distributed(cfg, DistributedConfig(actors=1), tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.fixture(scope="module")
def dense_short(tmp_path_factory):
    return short_highway3_scenario(tmp_path_factory.mktemp("scen"), 1200, 20, 15)


def collect_behind_the_layer(scenario, seed: int, steps: int, epsilon: float,
                             each_step=None):
    """``steps`` real SUMO steps of one env, guard off, behind the layer, its masks kept
    in the replay memory; ``each_step(memory, collector)`` runs before every step.
    Returns the observation signature and the memory."""
    from lanesim.agents.dqn.checkpoint import space_signature
    from lanesim.agents.dqn.envs import make_vector_env
    from lanesim.agents.dqn.networks import make_network
    from lanesim.agents.dqn.replay import ReplayMemory
    from lanesim.agents.dqn.train import Collector, make_shield

    cfg = DQNConfig(scenario=scenario, obs="sensor", safety="none", shield=True,
                    mask_loss=1.0, seed=seed)
    envs = make_vector_env(cfg, 1, processes=False)
    try:
        signature = space_signature(envs.single_observation_space)
        memory = ReplayMemory(500, signature, 1, masks=5)
        net = make_network(cfg, signature, 5)
        collector = Collector(envs, memory, np.random.default_rng(0), make_shield(cfg),
                              record_masks=True)
        collector.reset([seed])
        for _ in range(steps):
            if each_step is not None:
                each_step(memory, collector)
            collector.step(net, epsilon=epsilon)
    finally:
        envs.close()
    return signature, memory


@pytest.fixture(scope="module")
def shielded_batch(dense_short):
    """A batch of 32 from 60 random real SUMO steps behind the layer (with masks)."""
    signature, memory = collect_behind_the_layer(dense_short, seed=4, steps=60, epsilon=1.0)
    return signature, memory.sample(32, np.random.default_rng(2), gamma=0.99)


@pytest.mark.sumo
def test_the_keep_left_teacher_teaches_the_rules_pick_among_the_safe_actions(
        shielded_batch):
    """Updates with the keep-left teacher on one real batch: the mask's margin loss plus
    the loss towards the rule's pick falls, and the greedy actions become the picks."""
    from lanesim.agents.baselines import keep_left_actions
    from lanesim.agents.dqn.learner import Learner

    signature, batch = shielded_batch
    pick = torch.as_tensor(keep_left_actions(batch["safe"]))
    assert len(set(pick.tolist())) > 1  # the rule's pick changes with the traffic
    cfg = DQNConfig(obs="sensor", safety="none", shield=True, mask_loss=1.0,
                    mask_margin=1.0, teacher="keep_left", learning_rate=1e-3, seed=0)
    torch.manual_seed(0)
    learner = Learner(cfg, signature, 5)

    def taught() -> tuple[float, float]:
        with torch.no_grad():
            q = learner.online({k: torch.as_tensor(v) for k, v in batch["obs"].items()})
        loss = (mask_margin_loss(q, torch.as_tensor(batch["safe"]), 1.0)
                + demonstration_loss(q, pick, 1.0)).item()
        return loss, float((q.argmax(dim=1) == pick).float().mean())

    before, agree_before = taught()
    for _ in range(60):
        learner.update(batch)
    after, agree_after = taught()
    assert after < 0.5 * before and agree_after > agree_before and agree_after >= 0.9


@pytest.mark.sumo
def test_the_memory_keeps_the_mask_each_observation_was_acted_under(dense_short):
    """Real SUMO, guard off, behind the layer: the mask stored with each observation is
    the one the collector acted under (the env's and the layer's), and batches carry it."""
    seen = []

    def check(memory, collector):
        assert memory.safe[0, memory.current[0]].tolist() == collector.mask[0].tolist()
        seen.append(collector.mask[0].copy())

    _, memory = collect_behind_the_layer(dense_short, seed=3, steps=40, epsilon=0.5,
                                         each_step=check)
    assert len(seen) == 40
    assert not np.all(seen)  # dense traffic: the layer masked something
    batch = memory.sample(16, np.random.default_rng(1), gamma=0.99)
    assert batch["safe"].shape == (16, 5) and batch["safe"].any(axis=1).all()


@pytest.mark.sumo
def test_a_run_with_mask_loss_trains_and_drives_with_or_without_its_layer(tmp_path,
                                                                         dense_short,
                                                                         monkeypatch):
    from lanesim.agents.dqn.checkpoint import load_checkpoint
    from lanesim.agents.dqn.learner import Learner
    from lanesim.agents.dqn.train import train
    from lanesim.agents.registry import make_agent, parse_spec

    margins = []
    original = Learner.update

    def spy(self, batch):
        q = self.online(  # the margin loss of this batch, before the update
            {k: torch.as_tensor(v) for k, v in batch["obs"].items()})
        margins.append(mask_margin_loss(q, torch.as_tensor(batch["safe"]), 1.0).item())
        return original(self, batch)

    cfg = DQNConfig(scenario=dense_short, obs="sensor", total_steps=160, learning_starts=40,
                    buffer_size=500, batch_size=8, target_update_steps=40,
                    checkpoint_every=160, test_episodes=0, seed=3, safety="none",
                    shield=True, mask_loss=1.0, learning_rate=1e-3)
    monkeypatch.setattr(Learner, "update", spy)
    ckpt = train(cfg, tmp_path / "run", quiet=True, log=lambda *_: None)
    state = load_checkpoint(ckpt)
    assert state["config"]["mask_loss"] == 1.0 and "shield" in state
    assert state["config"]["teacher"] == "layer"  # the default
    assert len(margins) == 30 and np.mean(margins[-10:]) < np.mean(margins[:10])
    assert parse_spec(f"dqn_nolayer:{ckpt}") == ("dqn_nolayer", str(ckpt))
    alone, behind = make_agent(f"dqn_nolayer:{ckpt}"), make_agent(f"dqn:{ckpt}")
    assert alone.shield is None and behind.shield is not None
    assert alone.name == f"dqn_nolayer:{ckpt}"


def test_the_bundled_safe_network_without_its_layer():
    from lanesim.agents.registry import agent_forms, make_agent, parse_spec

    assert parse_spec("dqn_nolayer") == ("dqn_nolayer", None)
    policy = make_agent("dqn_nolayer")
    assert policy.name == "dqn_nolayer" and policy.shield is None
    assert make_agent("dqn_safe").shield is not None  # the shipped agent keeps its layer
    assert "dqn_nolayer:CHECKPOINT" in agent_forms()
    with pytest.raises(LanesimError, match="takes no argument"):
        parse_spec("dqn_safe:x.pt")
