"""How a training run stops early: Ctrl-C and SIGTERM end it at a step, saved.

A signal that landed wherever Python happened to be — inside an update, between
the optimiser's step and the update count, in the middle of a checkpoint — would
leave the run's state half-changed, and every step since the last checkpoint lost.
While :class:`StopRequests` is active the first SIGINT or SIGTERM only asks the loop
to stop: it finishes the step it is in, saves its checkpoint and learning curve, and
raises :class:`TrainingInterrupted`, which ``lanesim train`` turns into one line with
the command that continues the run (exit status 130). A second signal stops at once
(``KeyboardInterrupt``; the atomic writes leave the last checkpoint whole).

Env worker processes ignore both signals (:func:`ignore_stop_signals`): Ctrl-C
reaches the terminal's whole process group, and a worker that died of it would
take the step under way with it; the trainer closes them when it stops.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class TrainingInterrupted(KeyboardInterrupt):
    """Training was stopped by a signal after its checkpoint and learning curve were saved.

    ``finished``: the training steps were all done and only the Testing phase was cut short.
    """

    def __init__(self, signal_name: str, step: int, total_steps: int, checkpoint: Path,
                 curve: Path | None, finished: bool = False) -> None:
        self.signal_name, self.step, self.total_steps = signal_name, step, total_steps
        self.checkpoint, self.curve, self.finished = checkpoint, curve, finished
        super().__init__(f"{signal_name} at step {step}")

    def saved(self) -> str:
        """What was written: the checkpoint and, when there was one to draw, the curve."""
        curve = f" and {self.curve}" if self.curve is not None else ""
        return f"saved {self.checkpoint}{curve}"


class StopRequests:
    """Within ``with StopRequests() as stop``, SIGINT and SIGTERM set ``stop.signal``
    (the signal's name) instead of raising; a second one raises ``KeyboardInterrupt``.

    Signal handlers belong to the main thread: elsewhere this changes nothing.
    """

    def __init__(self) -> None:
        self.signal: str | None = None
        self._previous: dict[int, object] = {}

    def _request(self, signum: int, frame) -> None:
        if self.signal is not None:  # asked twice: the user does not want to wait
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> StopRequests:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._request) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}


def ignore_stop_signals() -> None:
    """In an env worker process: leave SIGINT and SIGTERM to the trainer, which stops it."""
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
