"""Image effects that make rendered frames honest for lane detection.

A clean bird's-eye frame is too easy: crisp paint on flat asphalt. The
:class:`Augmentation` options (all off by default, so existing renders do not
change) add what a camera looking down on a real road sees:

- **worn markings** — paint cut into short pieces, some faded towards the
  asphalt, some gone; fixed to the world (drawn into the cached road tiles), so
  the wear does not flicker from frame to frame;
- **sensor noise** — Gaussian noise per pixel and channel;
- **brightness** — a gain and an offset per frame (dusk, glare);
- **shadows** — soft-edged dark polygons (trees, bridges, trucks) over road and
  paint;
- **occlusion** — extra vehicles parked across lane markings near the ego, on
  top of the traffic that already hides paint when it changes lanes.

Everything random comes from one ``numpy`` generator seeded by
:attr:`Augmentation.seed` (and :meth:`BirdsEyeRenderer.reseed
<lanesim.observe.render.BirdsEyeRenderer.reseed>`), so a frame sequence is the same
for the same seed. Pure numpy/OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from lanesim.core.config import check, option
from lanesim.core.errors import LanesimError

#: Worn paint is cut into pieces about this long (world metres).
WEAR_PIECE_M = 1.5


@dataclass(frozen=True)
class Augmentation:
    """What to add to rendered frames; every effect is off at its default."""

    seed: int = option(0, doc="Seeds every random choice (wear pattern, per-frame effects).")
    worn_markings: float = option(
        0.0, min=0.0, max=1.0, doc="0..1: paint pieces keep between (1 − this) and all of "
        "their brightness; a third of this share of pieces is gone.")
    noise_std: float = option(0.0, min=0.0, doc="Standard deviation of per-pixel sensor "
                              "noise, in 0-255 levels.")
    brightness: float = option(0.0, min=0.0, max=1.0, doc="0..1: each frame is scaled by a "
                               "gain in [1 − b, 1 + b] and shifted by up to ±40·b.")
    shadows: int = option(0, min=0, doc="Each frame gets up to this many shadows.")
    shadow_darkness: float = option(0.45, min=0.0, max=1.0, doc="0..1: shadowed pixels lose "
                                    "this share of their light.")
    occluders: int = option(0, min=0, doc="Each frame gets up to this many extra vehicles "
                            "parked across lane markings.")

    def __post_init__(self) -> None:
        check(self, "augmentation")

    @property
    def per_frame(self) -> bool:
        """Any effect drawn anew on every frame."""
        return bool(self.noise_std or self.brightness or self.shadows or self.occluders)

    @property
    def enabled(self) -> bool:
        return self.per_frame or self.worn_markings > 0

    def with_seed(self, seed: int) -> Augmentation:
        return replace(self, seed=int(seed))


#: Named sets of effects, for the CLI and the benchmark.
PRESETS: dict[str, Augmentation] = {
    "none": Augmentation(),
    "worn": Augmentation(worn_markings=0.5),
    "noise": Augmentation(noise_std=12.0),
    "light": Augmentation(brightness=0.4),
    "shadows": Augmentation(shadows=4),
    "occluded": Augmentation(occluders=3),
    "all": Augmentation(worn_markings=0.4, noise_std=8.0, brightness=0.3, shadows=3,
                        occluders=2),
}


def preset(name: str, seed: int = 0) -> Augmentation:
    """A named preset (see :data:`PRESETS`) with the given seed."""
    if name not in PRESETS:
        raise LanesimError("augmentation", f"unknown preset {name!r}",
                           f"use one of {', '.join(PRESETS)}")
    return PRESETS[name].with_seed(seed)


def wear_pieces(lines: list[np.ndarray], amount: float, rng: np.random.Generator
                ) -> list[tuple[np.ndarray, float]]:
    """Cut paint polylines (world metres) into worn pieces: ``(piece, strength 0..1)``.

    Strength 1 is fresh paint, 0 bare asphalt; missing pieces are left out.
    """
    out: list[tuple[np.ndarray, float]] = []
    for line in lines:
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(arc[-1])
        n = max(1, math.ceil(total / WEAR_PIECE_M))
        cuts = np.linspace(0.0, total, n + 1)
        strength = rng.uniform(1.0 - amount, 1.0, n)
        gone = rng.random(n) < amount / 3
        for k in range(n):
            if gone[k]:
                continue
            inner = (arc > cuts[k]) & (arc < cuts[k + 1])
            s = np.concatenate([[cuts[k]], arc[inner], [cuts[k + 1]]])
            piece = np.stack([np.interp(s, arc, line[:, 0]), np.interp(s, arc, line[:, 1])], 1)
            out.append((piece, float(strength[k])))
    return out


def apply_frame_effects(frame: np.ndarray, aug: Augmentation, rng: np.random.Generator
                        ) -> np.ndarray:
    """Shadows, brightness and noise on an RGB uint8 frame (a new array)."""
    size_v, size_u = frame.shape[:2]
    out = frame.astype(np.float32)
    if aug.shadows:
        light = np.ones((size_v, size_u), np.float32)
        for _ in range(int(rng.integers(0, aug.shadows + 1))):
            # Mostly across the middle of the frame, where the ego's road runs.
            centre = np.array([rng.normal(size_u / 2, size_u / 8), rng.uniform(0, size_v)])
            radius = rng.uniform(0.05, 0.3) * size_u
            corners = int(rng.integers(3, 8))
            angles = np.sort(rng.uniform(0, 2 * math.pi, corners))
            r = radius * rng.uniform(0.5, 1.0, corners)
            poly = centre + np.stack([np.cos(angles) * r, np.sin(angles) * r], 1)
            cv2.fillPoly(light, [np.rint(poly).astype(np.int32)], 1.0 - aug.shadow_darkness)
        # Penumbra: a soft edge a few pixels wide, as sunlight through leaves gives.
        light = cv2.GaussianBlur(light, (0, 0), 1.5)
        out *= light[:, :, None]
    if aug.brightness:
        gain = rng.uniform(1.0 - aug.brightness, 1.0 + aug.brightness)
        offset = rng.uniform(-40.0, 40.0) * aug.brightness
        out = out * gain + offset
    if aug.noise_std:
        out += rng.normal(0.0, aug.noise_std, out.shape).astype(np.float32)
    return np.clip(out, 0, 255).astype(np.uint8)


def occluder_quads(boundary_samples: np.ndarray, centre_xy: tuple[float, float],
                   reach_m: float, count: int, rng: np.random.Generator
                   ) -> list[tuple[np.ndarray, bool]]:
    """Up to ``count`` vehicles across lane markings near ``centre_xy``: (world quad, truck?).

    ``boundary_samples``: (n, 4) points on the painted lines with their unit
    direction (x, y, dx, dy). Each vehicle is centred within half a metre of a
    line, along it, so it hides the paint under it.
    """
    if count <= 0 or not len(boundary_samples):
        return []
    d = np.hypot(boundary_samples[:, 0] - centre_xy[0], boundary_samples[:, 1] - centre_xy[1])
    near = np.flatnonzero(d <= reach_m)
    if not len(near):
        return []
    quads = []
    for i in rng.choice(near, size=min(int(rng.integers(0, count + 1)), len(near)),
                        replace=False):
        x, y, dx, dy = boundary_samples[i]
        truck = bool(rng.random() < 0.3)
        length, width = (12.0, 2.5) if truck else (4.5, 1.8)
        side = rng.uniform(-0.5, 0.5)
        cx, cy = x - dy * side, y + dx * side  # left normal of (dx, dy) is (-dy, dx)
        ax, ay = dx * length / 2, dy * length / 2
        nx, ny = -dy * width / 2, dx * width / 2
        quads.append((np.array([[cx + ax + nx, cy + ay + ny], [cx + ax - nx, cy + ay - ny],
                                [cx - ax - nx, cy - ay - ny], [cx - ax + nx, cy - ay + ny]]),
                      truck))
    return quads


def line_samples(lines: list[np.ndarray], step_m: float = 2.0) -> np.ndarray:
    """(n, 4) points every ``step_m`` along polylines with their unit direction."""
    rows = []
    for line in lines:
        seg = np.diff(line, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        for (x0, y0), (dx, dy), length in zip(line[:-1], seg, seg_len, strict=True):
            if length < 1e-6:
                continue
            t = np.arange(0.0, length, step_m)
            ux, uy = dx / length, dy / length
            rows.append(np.stack([x0 + ux * t, y0 + uy * t, np.full_like(t, ux),
                                  np.full_like(t, uy)], 1))
    return np.concatenate(rows) if rows else np.zeros((0, 4))
