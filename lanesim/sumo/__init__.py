"""The only package that imports libsumo/traci or runs SUMO's binaries."""

from lanesim.sumo.binaries import binary, netconvert, run_tool
from lanesim.sumo.simulation import (
    BACKENDS,
    Collision,
    EgoState,
    Neighbours,
    SecondSimulationWarning,
    Simulation,
    Snapshot,
    SumoConfig,
    libsumo_in_use,
    sumo_version,
)

__all__ = [
    "BACKENDS", "SecondSimulationWarning", "libsumo_in_use",
    "Collision", "EgoState", "Neighbours", "Simulation", "Snapshot", "SumoConfig",
    "binary", "netconvert", "run_tool", "sumo_version",
]
