"""The DQN update: Double DQN with a target network, Huber loss and gradient clipping.

A batch from prioritised replay carries importance-sampling ``weights``: each
transition's Huber loss is scaled by its weight before the mean (Schaul et al. 2016),
and the update leaves the batch's absolute TD errors in ``Learner.td_errors``.

With ``mask_loss`` the batch carries each state's ``safe`` actions (the safety
layer's mask when it was collected) and the update adds
:func:`mask_margin_loss`, DQfD's large-margin loss (Hester et al. 2018) with the
layer as the demonstrator: the network learns to rank every masked action below
the best allowed one, so its greedy action alone is one the layer allows. With
``teacher = "keep_left"`` the update also adds :func:`demonstration_loss` towards the
action the keep-left rule picks among the allowed ones
(:func:`~lanesim.agents.baselines.keep_left_actions`): the layer says what not to do,
the rule which safe action drives fast.

One :class:`Learner` serves the single-process trainer, the learner thread and the
distributed learner, so the update exists once.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lanesim.agents.baselines import keep_left_actions
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.networks import greedy_actions, make_network, to_tensors


def double_dqn_targets(online: nn.Module, target: nn.Module, batch: dict[str, Any],
                       gamma: float, device: torch.device) -> torch.Tensor:
    """y = r + γ·(1 − terminated)·Q_target(s', argmax_a Q_online(s', a)).

    Truncated transitions (time limit) are not terminal: they bootstrap. An n-step
    batch (:meth:`ReplayMemory.sample`) carries its rewards' sum in ``reward`` and
    ``γ^k`` in ``discount``, which then stands in for γ.
    """
    with torch.no_grad():
        next_obs = to_tensors(batch["next_obs"], device)
        best = online(next_obs).argmax(dim=1, keepdim=True)
        next_q = target(next_obs).gather(1, best).squeeze(1)
        reward = torch.as_tensor(batch["reward"], device=device)
        done = torch.as_tensor(batch["terminated"], device=device, dtype=torch.float32)
        if "discount" in batch:
            gamma = torch.as_tensor(batch["discount"], device=device)
        return reward + gamma * (1.0 - done) * next_q


def mask_margin_loss(q: torch.Tensor, safe: torch.Tensor, margin: float) -> torch.Tensor:
    """Mean over the batch of Σ over masked actions a of max(0, Q(s,a) − max over safe a'
    of Q(s,a') + ``margin``). The best safe value is a fixed target (no gradient): the
    loss only pushes masked actions down, and the TD loss alone sets the safe ones.
    Every row of ``safe`` holds at least one action (the layer's SLOWER fallback)."""
    best_safe = q.detach().masked_fill(~safe, -torch.inf).amax(dim=1, keepdim=True)
    hinge = F.relu(q - best_safe + margin).masked_fill(safe, 0.0)
    return hinge.sum(dim=1).mean()


def demonstration_loss(q: torch.Tensor, expert: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD's large-margin loss (Hester et al. 2018) towards one demonstrated action a_E
    per state (``expert``, int (batch,)): the batch mean of max over a of (Q(s,a) +
    ``margin`` where a ≠ a_E) − Q(s,a_E). Unlike :func:`mask_margin_loss` the gradient
    reaches Q(s,a_E) as well: it pushes the taught action up as much as the best other
    one down, so the loss moves no value level on its own (:func:`mask_margin_loss` with
    a single allowed action a state lets the pushes drag every value through the shared
    layers: trained so, a run's loss grows from ~2 to ~20,000 in 70k steps)."""
    expert = expert.long().unsqueeze(1)
    bonus = torch.full_like(q, margin).scatter(1, expert, 0.0)
    return ((q + bonus).amax(dim=1) - q.gather(1, expert).squeeze(1)).mean()


class Learner:
    """Online and target networks, optimiser, and one Double-DQN update."""

    def __init__(self, cfg: DQNConfig, signature: dict[str, list], n_actions: int,
                 device: str = "cpu") -> None:
        self.cfg = cfg
        self.device = torch.device(device)
        self.online = make_network(cfg, signature, n_actions).to(self.device)
        self.target = make_network(cfg, signature, n_actions).to(self.device)
        self.target.load_state_dict(self.online.state_dict())
        # The fused Adam kernel does the whole step in one pass (measured 3 ms → 1 ms).
        self.optimizer = torch.optim.Adam(self._trainable(), lr=cfg.learning_rate,
                                          eps=cfg.adam_eps, fused=True)
        self.updates = 0
        #: |δ| of each transition of the latest prioritised batch (its new priorities).
        self.td_errors: np.ndarray | None = None

    def _trainable(self):
        for name, p in self.online.named_parameters():
            if self.cfg.freeze_conv and name.startswith("conv."):
                p.requires_grad_(False)
                continue
            yield p

    def update(self, batch: dict[str, Any]) -> float:
        y = double_dqn_targets(self.online, self.target, batch, self.cfg.gamma, self.device)
        q = self.online(to_tensors(batch["obs"], self.device))
        action = torch.as_tensor(batch["action"], device=self.device).unsqueeze(1)
        q_taken = q.gather(1, action).squeeze(1)
        if "weights" in batch:  # prioritised replay: each sample's Huber loss, IS-weighted
            weights = torch.as_tensor(batch["weights"], device=self.device)
            loss = (weights * F.smooth_l1_loss(q_taken, y, reduction="none")).mean()
            self.td_errors = (y - q_taken).detach().abs().cpu().numpy()
        else:
            loss = F.smooth_l1_loss(q_taken, y)  # Huber
        if self.cfg.mask_loss:
            safe = torch.as_tensor(batch["safe"], device=self.device)
            taught = mask_margin_loss(q, safe, self.cfg.mask_margin)
            if self.cfg.teacher == "keep_left":  # and the rule's pick among the safe ones
                pick = torch.as_tensor(keep_left_actions(batch["safe"]), device=self.device)
                taught = taught + demonstration_loss(q, pick, self.cfg.mask_margin)
            loss = loss + self.cfg.mask_loss * taught
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.online.parameters(), self.cfg.max_grad_norm,
                                 foreach=True)
        self.optimizer.step()
        self.updates += 1
        return float(loss.item())

    def sync_target(self) -> None:
        self.target.load_state_dict(self.online.state_dict())

    def act(self, obs: dict[str, np.ndarray], mask: np.ndarray | None) -> np.ndarray:
        return greedy_actions(self.online, obs, mask, self.device)
