"""Which SUMO ``--seed`` an episode runs: one number per (batch seed, episode) pair.

Batches, ``lanesim run``, ``lanesim detect`` and ``lanesim warm`` all map a seed
and an episode number to SUMO's seed here, so the same pair is the same traffic
everywhere. Kept apart from the runner so that reading a batch spec does not
import the environment.
"""

from __future__ import annotations

#: Episodes one seed may have; seed ``s`` owns SUMO seeds ``s·1000 … s·1000 + 999``.
MAX_EPISODES_PER_SEED = 1000


def episode_seed(seed: int, episode: int) -> int:
    """The SUMO seed of episode ``episode`` of seed ``seed`` (distinct for each pair)."""
    return seed * MAX_EPISODES_PER_SEED + episode
