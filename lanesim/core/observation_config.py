"""The ``[observation]`` section of a scenario: what each ego sees, and its rules.

:class:`ObservationConfig` is the section; :func:`check_observation` refuses what its
option bounds cannot say (image extents, feature names, the occupancy grid's shape and
memory). :mod:`lanesim.core.scenario` puts it together with the other sections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lanesim.core.config import option
from lanesim.core.errors import LanesimError
from lanesim.core.tables import size_text

#: highway-env's kinematics columns lanesim computes, and its default selection.
KINEMATICS_FEATURES = ("presence", "x", "y", "vx", "vy", "heading", "cos_h", "sin_h")
KINEMATICS_DEFAULT = ("presence", "x", "y", "vx", "vy", "cos_h", "sin_h")
#: highway-env's occupancy-grid layers (all of them by default, as there).
GRID_FEATURES = ("presence", "vx", "vy", "on_road")
#: Range of a set image extent (observation.image_across_m / image_along_m; 0: derived).
IMAGE_EXTENT_M = (10.0, 1000.0)
#: The road under the observation image is rasterised at its finer axis' scale: the
#: image's longer side at that scale may span this many pixels (render_size_px's limit).
IMAGE_FINE_SIDE_PX = 2048
#: Most memory one occupancy-grid observation may take (float32 per cell and layer):
#: 256 × 256 cells of all four layers. Replay memories and vector envs hold many
#: observations, and every decision tests each cell against the nearby lanes.
MAX_GRID_OBSERVATION_BYTES = 2**20


@dataclass(frozen=True)
class ObservationConfig:
    image: bool = option(True, doc="grayscale bird's-eye image stack")
    sensor: bool = option(True, doc="360-ray occupancy sensor stack")
    ego: bool = option(True, doc="ego state vector")
    stack: int = option(4, doc="frames per stack (newest last)", min=1, max=16)
    image_size_px: int = option(80, doc="observation image side", min=16, max=512)
    render_size_px: int = option(320, doc="full-resolution frame side", min=64, max=2048)
    metres_per_pixel: float = option(0.3125, doc="render scale of the full frame",
                                     min=0.01, max=5.0)
    image_across_m: float = option(0.0, doc="ground the image spans across the ego's heading "
                                   "(0: the full frame's, render_size_px × metres_per_pixel)",
                                   min=0.0, max=IMAGE_EXTENT_M[1])
    image_along_m: float = option(0.0, doc="ground the image spans along the ego's heading "
                                  "(0: the full frame's); pixels need not be square",
                                  min=0.0, max=IMAGE_EXTENT_M[1])
    image_ahead_fraction: float = option(0.5, doc="share of image_along_m in front of the "
                                         "ego's centre (0.5: centred)", min=0.0, max=1.0)
    sensor_range_m: float = option(100.0, doc="ray length; distances are ÷ this", min=1.0,
                                   max=500.0)
    sensor_road_edges: bool = option(False, doc="rays also stop at the road's outer edges")
    lane_detection: bool = option(False, doc="run lane detection each decision")
    # highway-env's observation types (lanesim.observe.highway_types), same meaning and
    # normalisation; x is along the road at the ego, y to its right.
    kinematics: bool = option(False, doc="highway-env Kinematics: the ego and its nearest "
                              "vehicles × features, (vehicles_count, features) float32")
    vehicles_count: int = option(15, doc="kinematics rows (the ego first)", min=1, max=100)
    features: tuple[str, ...] = option(KINEMATICS_DEFAULT, doc="kinematics columns, any of "
                                       + ", ".join(KINEMATICS_FEATURES))
    see_behind: bool = option(False, doc="kinematics also lists vehicles more than two ego "
                              "lengths behind (highway-env's default: no)")
    perception_distance_m: float = option(200.0, doc="how far kinematics and "
                                          "time_to_collision see; x is ÷ this", min=1.0,
                                          max=500.0)
    occupancy_grid: bool = option(False, doc="highway-env OccupancyGrid: grid_features × "
                                  "cells around the ego, float32")
    grid_size_m: tuple[float, ...] = option((-27.5, 27.5, -27.5, 27.5), doc="grid extent "
                                            "[x_min, x_max, y_min, y_max] around the ego")
    grid_step_m: tuple[float, ...] = option((5.0, 5.0), doc="cell size [x, y]")
    grid_features: tuple[str, ...] = option(GRID_FEATURES, doc="grid layers, any of "
                                            + ", ".join(GRID_FEATURES))
    time_to_collision: bool = option(False, doc="highway-env TimeToCollision: (3 speeds, 3 "
                                     "lanes, horizon ÷ decision interval) in [0, 1]")
    ttc_horizon_s: float = option(10.0, doc="time_to_collision horizon", min=0.5, max=60.0)

    @property
    def image_ground_m(self) -> tuple[float, float]:
        """(across, along) ground of the observation image, a 0 key resolved."""
        full_m = self.render_size_px * self.metres_per_pixel
        return self.image_across_m or full_m, self.image_along_m or full_m

    @property
    def reach_m(self) -> float:
        """How far around the ego the enabled parts look (subscription, window keep-out)."""
        reach = self.sensor_range_m
        if self.image:  # its farthest corner
            across, along = self.image_ground_m
            ahead = max(self.image_ahead_fraction, 1 - self.image_ahead_fraction)
            reach = max(reach, math.hypot(across / 2, along * ahead))
        if self.kinematics or self.time_to_collision:
            reach = max(reach, self.perception_distance_m)
        if self.occupancy_grid:
            x0, x1, y0, y1 = self.grid_size_m
            reach = max(reach, math.hypot(max(-x0, x1), max(-y0, y1)) + 10.0)
        return reach


def check_observation(obs: ObservationConfig, where: str) -> None:
    """Refuse what the option bounds cannot say: extents, features, the grid's shape and
    its memory, each in one line naming ``where``."""
    lo, hi = IMAGE_EXTENT_M
    for key in ("image_across_m", "image_along_m"):
        value = getattr(obs, key)
        if 0 < value < lo:
            raise LanesimError(where, f"observation.{key} = {value!r} is out of range",
                               f"give 0 (the full frame's extent) or {lo:g} to {hi:g} m")
    across, along = obs.image_ground_m
    side_px = max(across, along) / min(across, along) * obs.image_size_px
    if side_px > IMAGE_FINE_SIDE_PX:
        raise LanesimError(where, f"observation image of {across:g} m × {along:g} m at "
                           f"image_size_px = {obs.image_size_px} is too elongated",
                           "its road is drawn at the finer axis' scale, where the longer "
                           f"side would be {side_px:.0f} px; keep longer ÷ shorter × "
                           f"image_size_px ≤ {IMAGE_FINE_SIDE_PX}")
    for key, allowed in (("features", KINEMATICS_FEATURES), ("grid_features", GRID_FEATURES)):
        value = getattr(obs, key)
        bad = [f for f in value if f not in allowed] or ([] if value else ["(none)"])
        if bad or len(set(value)) != len(value):
            raise LanesimError(where, f"observation.{key} = {list(value)!r} is not allowed",
                               f"give distinct names from {', '.join(allowed)}")
    x0, x1, y0, y1 = (*obs.grid_size_m, 0, 0, 0, 0)[:4]
    if len(obs.grid_size_m) != 4 or x0 >= x1 or y0 >= y1:
        raise LanesimError(where, f"observation.grid_size_m = {list(obs.grid_size_m)!r} is not "
                           "allowed", "give [x_min, x_max, y_min, y_max] with min < max")
    steps = obs.grid_step_m
    if len(steps) != 2 or min(steps) <= 0 or x1 - x0 < steps[0] or y1 - y0 < steps[1]:
        raise LanesimError(where, f"observation.grid_step_m = {list(steps)!r} is not allowed",
                           "give [x, y] cell sizes > 0 and no larger than the grid")
    if obs.occupancy_grid:
        _check_grid_memory(obs, where)


def _check_grid_memory(obs: ObservationConfig, where: str) -> None:
    """Refuse a grid whose observation would not fit MAX_GRID_OBSERVATION_BYTES (a tiny
    step or a huge extent asks for gigabytes, or terabytes, per decision)."""
    x0, x1, y0, y1 = obs.grid_size_m
    # The cells as OccupancyGridObservation counts them; Python ints cannot overflow.
    cells_x, cells_y = math.floor((x1 - x0) / obs.grid_step_m[0]), \
        math.floor((y1 - y0) / obs.grid_step_m[1])
    layers = len(obs.grid_features)
    grid_bytes = cells_x * cells_y * layers * 4
    if grid_bytes > MAX_GRID_OBSERVATION_BYTES:
        most = MAX_GRID_OBSERVATION_BYTES // (4 * layers)
        raise LanesimError(where, f"observation.grid_size_m = {list(obs.grid_size_m)!r} at "
                           f"grid_step_m = {list(obs.grid_step_m)!r} is {cells_x} × {cells_y} "
                           f"cells × {layers} layers ({size_text(grid_bytes)} per observation)",
                           f"one observation may take at most "
                           f"{size_text(MAX_GRID_OBSERVATION_BYTES)}, as replay memories and "
                           f"vector envs hold many: at most {most} cells with {layers} "
                           "grid_features; give a larger grid_step_m or a smaller grid_size_m")
