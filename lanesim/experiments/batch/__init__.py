"""Batches: many scenarios × agents × seeds × episodes, one command, one report.

:func:`~lanesim.experiments.batch.spec.resolve` reads and checks a batch spec (TOML);
:func:`~lanesim.experiments.batch.run.run_batch` runs it on the ``local`` backend (spawned
worker processes, :mod:`lanesim.experiments.batch.local`) or on Ray
(:mod:`lanesim.experiments.batch.ray_backend`), resuming a folder it ran into before. Each
episode is one task with its own seed, so both backends give the same rows.
"""

from lanesim.experiments.batch.run import BatchResult, run_batch
from lanesim.experiments.batch.spec import BatchSpec, Task, resolve

__all__ = ["BatchResult", "BatchSpec", "Task", "resolve", "run_batch"]
