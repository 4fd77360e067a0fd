"""The options one SUMO run starts with (:class:`SumoConfig`), every one set explicitly."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SumoConfig:
    """Every SUMO option lanesim sets; nothing is left to SUMO's defaults silently."""

    net_file: Path
    route_files: tuple[Path, ...]
    seed: int
    step_length_s: float = 0.1
    lane_change_duration_s: float = 2.0
    #: Non-positive disables teleports (SUMO's convention); teleports are counted anyway.
    time_to_teleport_s: float = -1.0
    collision_action: str = "warn"
    begin_s: float = 0.0
    #: A saved state (``Simulation.save_state``) to start from instead of ``begin_s``.
    load_state: Path | None = None
    extra_args: tuple[str, ...] = ()

    def args(self) -> list[str]:
        state = ["--load-state", str(self.load_state)] if self.load_state else []
        return [*state,
            "--net-file", str(self.net_file),
            "--route-files", ",".join(str(p) for p in self.route_files),
            "--seed", str(int(self.seed)),
            "--step-length", f"{self.step_length_s:g}",
            "--lanechange.duration", f"{self.lane_change_duration_s:g}",
            "--time-to-teleport", f"{self.time_to_teleport_s:g}",
            "--collision.action", self.collision_action,
            "--collision.check-junctions", "true",
            "--begin", f"{self.begin_s:g}",
            "--no-step-log", "true",
            "--no-warnings", "true",
            "--duration-log.disable", "true",
            *self.extra_args,
        ]
