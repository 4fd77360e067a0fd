"""The policy interface every lanesim agent implements.

A policy maps an observation to an action: ``act(obs, info) -> int``, with
``reset(seed)`` at each episode start. ``ego_driver`` tells the runner who
drives the ego: ``"agent"`` (the policy's actions are executed) or one of SUMO's
own drivers (``"sumo"``, ``"sumo_keep_lane"``), for baselines whose actions are
ignored.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Policy(Protocol):
    name: str
    ego_driver: str

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: Any, info: dict | None = None) -> int: ...
