"""The SUMO backend: the only package that imports libsumo/traci or runs SUMO's binaries.

- :mod:`~lanesim.sim.sumo.types` — the value types a step hands out (:class:`Snapshot`,
  :class:`EgoState`, :class:`Neighbours`, :class:`Collision`); numpy only;
- :mod:`~lanesim.sim.sumo.simulation` — :class:`Simulation`, one running SUMO, and
  :class:`SumoConfig`, every option it is started with;
- :mod:`~lanesim.sim.sumo.binaries` — ``sumo``, ``netconvert`` and SUMO's tools from
  the pinned wheel;
- :mod:`~lanesim.sim.sumo.vehicles` — background vehicles moved in and out of a run.

The value types are imported here eagerly and everything else on first use, so
that the renderer, the sensor and lane detection can import the types without
loading sumolib or a backend.
"""

from importlib import import_module

from lanesim.sim.sumo.types import Collision, EgoState, Neighbours, Snapshot

#: Public names that live in a module with SUMO behind it, loaded when first used.
_LAZY = {
    "BACKENDS": "simulation", "SecondSimulationWarning": "simulation",
    "Simulation": "simulation", "SumoConfig": "config",
    "libsumo_in_use": "simulation", "sumo_version": "simulation",
    "binary": "binaries", "netconvert": "binaries", "run_tool": "binaries",
}

__all__ = [
    "Collision", "EgoState", "Neighbours", "Snapshot", *_LAZY,
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'lanesim.sim.sumo' has no attribute {name!r}")
    value = getattr(import_module(f"lanesim.sim.sumo.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
