"""Observation parts: image stack, ray-sensor stack and ego state vector.

Each part has a ``key`` in the ``Dict`` observation, a ``space()``, and
``reset(view)`` / ``observe(view)`` that return its array for the current
decision (``reset`` fills a stack with the first frame). The scenario's
``[observation]`` section picks the parts; the env only loops over them, the
way highway-env composes its ``ObservationType``s.

=========  =========================  ==========================================
key        dtype, shape               content
=========  =========================  ==========================================
image      uint8 (stack, H, W)        grayscale bird's-eye frames, heading up,
                                      newest last; H = W = image_size_px over
                                      image_across_m × image_along_m (default:
                                      the full frame's ground), the ego
                                      image_ahead_fraction of the way down
sensor     float32 (stack, 360)       ray i: i° clockwise from the heading;
                                      distance to first obstacle ÷ range, 1 free
ego        float32 (6,) or (9,)       speed ÷ max, target speed ÷ max, lane index
                                      ÷ (lanes − 1), lane count ÷ 8, lateral
                                      offset ÷ half lane width, lane change in
                                      progress; with lane detection also the
                                      detected lane index ÷ (lanes − 1), offset ÷
                                      half lane width, confidence
=========  =========================  ==========================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from lanesim.core.scenario import ObservationConfig
from lanesim.sim.sumo import EgoState, Snapshot

#: Lane counts are normalised by this (no road has more lanes than this here).
MAX_LANES = 8


@dataclass
class DecisionView:
    """What the observation parts may look at for one decision."""

    snapshot: Snapshot
    ego: EgoState  # the latest known ego state (kept when the ego has left)
    target_speed_mps: float
    max_speed_mps: float
    lane_count: int
    lane_width_m: float
    lane_change_in_progress: bool
    frame: Callable[[], np.ndarray]  # full-resolution RGB frame, rendered on demand
    detection: Any | None = None  # lane-detection estimate when enabled


class _Stack:
    """A fixed-size stack of the newest frames, newest last."""

    def __init__(self, depth: int, shape: tuple[int, ...], dtype) -> None:
        self.frames = np.zeros((depth, *shape), dtype=dtype)

    def fill(self, frame: np.ndarray) -> np.ndarray:
        self.frames[:] = frame
        return self.frames.copy()

    def push(self, frame: np.ndarray) -> np.ndarray:
        self.frames[:-1] = self.frames[1:]
        self.frames[-1] = frame
        return self.frames.copy()


class ImageObservation:
    key = "image"

    def __init__(self, cfg: ObservationConfig, draw: Callable[[DecisionView], np.ndarray]):
        self.size = cfg.image_size_px
        self._draw = draw  # the view → a (size, size) uint8 grayscale image
        self._stack = _Stack(cfg.stack, (self.size, self.size), np.uint8)

    def space(self) -> spaces.Space:
        return spaces.Box(0, 255, self._stack.frames.shape, np.uint8)

    def reset(self, view: DecisionView) -> np.ndarray:
        return self._stack.fill(self._draw(view))

    def observe(self, view: DecisionView) -> np.ndarray:
        return self._stack.push(self._draw(view))


class SensorObservation:
    key = "sensor"

    def __init__(self, cfg: ObservationConfig, sensor) -> None:
        self._sensor = sensor
        self._stack = _Stack(cfg.stack, (360,), np.float32)

    def space(self) -> spaces.Space:
        return spaces.Box(0.0, 1.0, self._stack.frames.shape, np.float32)

    def _read(self, view: DecisionView) -> np.ndarray:
        return self._sensor.read(view.ego, view.snapshot.neighbours)

    def reset(self, view: DecisionView) -> np.ndarray:
        return self._stack.fill(self._read(view))

    def observe(self, view: DecisionView) -> np.ndarray:
        return self._stack.push(self._read(view))


class EgoObservation:
    key = "ego"

    def __init__(self, cfg: ObservationConfig) -> None:
        self.with_detection = cfg.lane_detection
        self.size = 9 if self.with_detection else 6

    def space(self) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (self.size,), np.float32)

    def reset(self, view: DecisionView) -> np.ndarray:
        return self.observe(view)

    def observe(self, view: DecisionView) -> np.ndarray:
        ego = view.ego
        lanes = max(view.lane_count, 1)
        half_width = max(view.lane_width_m / 2, 1e-6)
        values = [
            ego.speed_mps / view.max_speed_mps,
            view.target_speed_mps / view.max_speed_mps,
            ego.lane_index / max(lanes - 1, 1),
            lanes / MAX_LANES,
            ego.lateral_offset_m / half_width,
            float(view.lane_change_in_progress),
        ]
        if self.with_detection:
            det = view.detection
            if det is None or det.ego_lane_index is None:
                values += [0.0, 0.0, 0.0]
            else:
                values += [det.ego_lane_index / max(lanes - 1, 1),
                           det.ego_offset_m / half_width, det.confidence]
        out = np.asarray(values, dtype=np.float32)
        # np.clip's value, without its per-call overhead (most of this part's time)
        return np.minimum(np.maximum(out, -1.0, out=out), 1.0, out=out)


def build_parts(cfg: ObservationConfig, draw_image, sensor) -> list:
    """The parts the scenario enables, in a fixed order (image, sensor, ego)."""
    parts: list = []
    if cfg.image:
        parts.append(ImageObservation(cfg, draw_image))
    if cfg.sensor:
        parts.append(SensorObservation(cfg, sensor))
    if cfg.ego:
        parts.append(EgoObservation(cfg))
    return parts
