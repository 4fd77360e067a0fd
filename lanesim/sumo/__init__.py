"""The only package that imports libsumo/traci or runs SUMO's binaries."""

from lanesim.sumo.binaries import binary, netconvert, run_tool
from lanesim.sumo.simulation import (
    Collision,
    EgoState,
    Neighbours,
    Simulation,
    Snapshot,
    SumoConfig,
    sumo_version,
)

__all__ = [
    "Collision", "EgoState", "Neighbours", "Simulation", "Snapshot", "SumoConfig",
    "binary", "netconvert", "run_tool", "sumo_version",
]
