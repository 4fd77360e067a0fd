"""The learner in a thread beside the env steps: same replay ratio, same result every run.

The single-process trainer runs its updates between env steps (``learner_lag``
= 0, the default): an image + sensor update (~16 ms) every 4 steps leaves the env
idle for most of that time, and the env leaves the learner idle while it steps.
With ``learner_lag`` > 0 the two overlap: the envs step in worker processes, the
main thread collects, and a learner thread (torch runs its kernels without
Python's lock) does the updates.

What happens is fixed by the seed, never by timing:

- The main thread decides the work exactly as the inline trainer does
  (:meth:`~lanesim.agents.dqn.training.Run.plan`): at the same env steps it samples the
  same kind of batch from the replay memory as it is then, and queues it with
  the target copies due; the thread works through the queue in order.
- The ε-greedy actions come from the weights published after update ``j``: a
  copy taken every ``publish_every`` updates, ``j`` the latest multiple of it at
  least ``learner_lag`` updates behind the updates queued so far. If the
  learner is slower than that, the main thread waits for it (the learner is the
  bottleneck then, as it is inline); if the envs are slower, the learner waits
  for batches. So the acting weights are 1–2 publishing periods old, as an
  Ape-X actor's are.
- The logged loss is that of the update the acting weights come from.
"""

from __future__ import annotations

import queue
import threading
from typing import Any

import torch
from torch import nn

from lanesim.agents.dqn.replay import ReplayMemory

#: Updates between two copies of the weights for acting (16 env steps at the default ratio).
PUBLISH_EVERY = 4
#: The lag the benchmarks and ``studies/lag_study.py`` measured (``learner_lag`` is 0 by
#: default: the thread is not yet shown to learn as well as inline updates).
MEASURED_LAG = 8


class Learning:
    """The learner's side of the training loop, inline (``learner_lag`` = 0).

    After each step of the envs :meth:`step_done` does the updates due (and a
    target copy); the envs act with the online network; ``loss`` is the latest.
    """

    def __init__(self, run, memory: ReplayMemory, new_steps: int) -> None:
        self.run, self.memory, self.new_steps = run, memory, new_steps
        self.loss = float("nan")

    def step_done(self) -> None:
        loss = self.run.maybe_update(self.memory, self.new_steps)
        self.loss = self.loss if loss is None else loss

    def acting_net(self) -> nn.Module:
        return self.run.learner.online

    def drain(self) -> None:
        """Nothing is left to do: updates are done as they fall due."""

    def close(self) -> None:
        """Nothing to stop."""


def start_learning(run, memory: ReplayMemory, new_steps: int, make_net) -> Learning:
    """Inline learning, or the learner thread when ``run.cfg.learner_lag`` > 0;
    ``new_steps`` env steps are taken per step of the envs, ``make_net()`` makes an
    empty network of the run's shape (the thread's acting copy)."""
    lag = run.cfg.learner_lag
    if lag == 0:
        return Learning(run, memory, new_steps)
    return LearnerThread(run, memory, new_steps, lag, make_net)


class LearnerThread(Learning):
    """Runs a :class:`~lanesim.agents.dqn.training.Run`'s updates in order on a thread
    of its own."""

    def __init__(self, run, memory: ReplayMemory, new_steps: int, lag: int,
                 make_net) -> None:
        super().__init__(run, memory, new_steps)
        self.lag = lag
        self.learner = run.learner
        self.acting: nn.Module = make_net()  # the weights the envs are driven with
        self.acting.load_state_dict(self.learner.online.state_dict())
        self.acting_version = self.learner.updates
        self.queued = self.learner.updates  # updates handed to the thread so far
        self.finished = self.learner.updates  # updates the thread has done
        self.items_put = self.items_done = 0  # updates and target copies, queued and done
        self.published: dict[int, tuple[dict[str, torch.Tensor], float]] = {}
        self.error: BaseException | None = None
        self.work: queue.SimpleQueue = queue.SimpleQueue()
        self.changed = threading.Condition()
        self.thread = threading.Thread(target=self._serve, name="learner", daemon=True)
        self.thread.start()

    # -- the main thread ----------------------------------------------------------

    def step_done(self) -> None:
        """The learner's share of the step: its batches sampled now, run in order."""
        cfg = self.run.cfg
        updates, sync = self.run.plan(self.memory, self.new_steps)
        items = [self.memory.sample(cfg.batch_size, self.run.rng, gamma=cfg.gamma,
                                    n_step=cfg.n_step) for _ in range(updates)]
        items += ["sync"] if sync else []
        self.queued += updates
        self.items_put += len(items)
        for item in items:
            self.work.put(item)

    def acting_net(self) -> nn.Module:
        """The network to act with now; waits for the learner if it is behind."""
        due = (self.queued - self.lag) // PUBLISH_EVERY * PUBLISH_EVERY
        if due > self.acting_version:
            weights, self.loss = self._wait_for(lambda: self.published.get(due))
            self.acting.load_state_dict(weights)
            self.acting_version = due
            with self.changed:
                for version in [v for v in self.published if v <= due]:
                    del self.published[version]
        return self.acting

    def drain(self) -> None:
        """Wait until every queued update is done (before a checkpoint, at the end)."""
        self._wait_for(lambda: self.items_done >= self.items_put or None)

    def close(self) -> None:
        self.work.put(None)
        self.thread.join(timeout=60)

    def _wait_for(self, ready) -> Any:
        with self.changed:
            while True:
                if self.error is not None:
                    raise RuntimeError("the learner thread failed") from self.error
                value = ready()
                if value is not None:
                    return value
                self.changed.wait(timeout=1.0)

    # -- the learner thread -------------------------------------------------------

    def _serve(self) -> None:
        try:
            while (item := self.work.get()) is not None:
                if isinstance(item, str):  # "sync": the target copy due at this point
                    self.learner.sync_target()
                    with self.changed:
                        self.items_done += 1
                        self.changed.notify_all()
                    continue
                loss = self.learner.update(item)
                weights = None
                if (self.finished + 1) % PUBLISH_EVERY == 0:
                    weights = {k: v.detach().clone()
                               for k, v in self.learner.online.state_dict().items()}
                with self.changed:
                    self.finished += 1
                    self.items_done += 1
                    if weights is not None:
                        self.published[self.finished] = (weights, loss)
                    self.changed.notify_all()
        except BaseException as err:  # handed to the main thread at its next wait
            with self.changed:
                self.error = err
                self.changed.notify_all()
