"""The value types a simulation step hands out: the ego, its neighbours, collisions.

A :class:`Snapshot` is what :class:`~lanesim.sim.sumo.Simulation` returns after each
decision; the renderer, the sensor, the observations, the KPIs and lane
detection read it. These are plain dataclasses over numpy arrays, so
any module may import them without loading sumolib or a SUMO backend.
Positions and angles follow SUMO's conventions (front bumper centre; 0° =
north, clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class EgoState:
    x_m: float  # front bumper centre, SUMO convention
    y_m: float
    angle_deg: float  # SUMO: 0 = north, clockwise
    speed_mps: float
    length_m: float
    width_m: float
    lane_index: int
    lane_id: str
    road_id: str
    lane_pos_m: float
    lateral_offset_m: float  # from the lane's centre line, positive = left
    odometer_m: float
    leader_id: str | None
    leader_gap_m: float

    @property
    def centre_m(self) -> tuple[float, float]:
        heading = math.radians(self.angle_deg)
        return (self.x_m - math.sin(heading) * self.length_m / 2,
                self.y_m - math.cos(heading) * self.length_m / 2)


@dataclass(frozen=True)
class Neighbours:
    """Vehicles within the subscription range, ego excluded, as parallel arrays."""

    ids: tuple[str, ...]
    front_xy_m: np.ndarray  # (n, 2)
    angle_deg: np.ndarray
    speed_mps: np.ndarray
    length_m: np.ndarray
    width_m: np.ndarray
    lane_index: np.ndarray
    lane_pos_m: np.ndarray
    road_ids: tuple[str, ...]
    type_ids: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.ids)

    def centres_m(self) -> np.ndarray:
        heading = np.radians(self.angle_deg)
        half = self.length_m / 2
        return self.front_xy_m - np.stack([np.sin(heading) * half, np.cos(heading) * half], 1)

    @staticmethod
    def empty() -> Neighbours:
        z = np.zeros(0)
        return Neighbours((), np.zeros((0, 2)), z, z, z, z, z.astype(int), z, (), ())


@dataclass(frozen=True)
class Collision:
    other_id: str
    kind: str  # SUMO's collision type: 'collision', 'side', 'frontal', 'junction', ...
    ego_is_collider: bool


@dataclass
class Snapshot:
    """What happened during one decision and where everyone is at its end."""

    time_s: float
    ego: EgoState | None
    neighbours: Neighbours
    collisions: list[Collision] = field(default_factory=list)
    ego_teleported: bool = False
    ego_arrived: bool = False
