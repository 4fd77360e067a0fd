"""Bird's-eye frames of the ego's neighbourhood, drawn from the network's true geometry.

:class:`BirdsEyeRenderer` turns an :class:`~lanesim.sim.sumo.EgoState` and its
:class:`~lanesim.sim.sumo.Neighbours` into a full-resolution RGB frame: ego centred,
ego heading up, road surface (normal and internal junction lanes, so merges and
lane drops look continuous), lane markings dashed or solid as
:attr:`RoadNetwork.boundaries <lanesim.sim.network.RoadNetwork.boundaries>` says,
and vehicles as oriented rectangles coloured by type with the ego highlighted.
The road never changes, so it is rasterised once at render scale into
world-aligned square tiles (:mod:`lanesim.observe.road_tiles`: built lazily, kept in a
bounded LRU cache); a frame is one ``cv2.warpAffine`` out of the 2×2 mosaic of
tiles under the view, plus the vehicles. Lane detection scores itself against
the network's lanes through :meth:`BirdsEyeRenderer.world_to_pixel`, which is
the frame's own transform.
Pure numpy/OpenCV: no SUMO, no display.

Pixel convention (OpenCV's): column ``u`` grows right, row ``v`` grows down,
integer coordinates are pixel centres (``frame[v, u]``), and the ego's centre
is at ``(W/2, H/2)``. A point ``f`` metres ahead of the ego's centre and ``s``
metres to its right is at ``u = W/2 + s/mpp``, ``v = H/2 - f/mpp``. A
:class:`FrameView` changes that for the observation image: its own ground
extent per axis (pixels need not be square) and the ego ``ahead_fraction`` of
the way down (that share of the view lies ahead), so ``u = W/2 + s/mpp_across``,
``v = H·ahead_fraction - f/mpp_along``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from lanesim.core.config import check, option
from lanesim.observe.augment import (
    Augmentation,
    apply_frame_effects,
    line_samples,
    occluder_quads,
)
from lanesim.observe.road_tiles import RoadTiles
from lanesim.sim.network import RoadNetwork
from lanesim.sim.sumo import EgoState, Neighbours

RGB = tuple[int, int, int]
#: View orientations of render() and video frames.
VIEWS = ("road_up", "heading_up")

#: Fractional bits of the fixed-point coordinates handed to OpenCV's fill calls.
_SHIFT = 4
_ONE = 1 << _SHIFT
#: A vehicle's corners from its front point, in drawing order (front-left,
#: front-right, back-right, back-left): steps along its half length ahead and
#: its half width to the right.
_AHEAD_STEPS = np.array([0.0, 0.0, -2.0, -2.0])
_RIGHT_STEPS = np.array([-1.0, 1.0, 1.0, -1.0])


def _heavy_vehicle_prefixes() -> dict[str, RGB]:
    truck = (245, 170, 35)
    return {"truck": truck, "bus": truck, "coach": truck, "trailer": truck,
            "delivery": truck}


@dataclass(frozen=True)
class RenderOptions:
    """How a frame looks, and what augmentation makes it harder (off by default)."""

    size_px: int = option(320, min=8, doc="Frame side in pixels (frames are square).")
    metres_per_pixel: float = option(0.3125, min=0.0, min_open=True, doc="Render scale; "
                                     "0.3125 m/px shows 100 m × 100 m at 320 px.")
    background_rgb: RGB = option((92, 124, 78), min=0, max=255, doc="Off-road ground.")
    road_rgb: RGB = option((58, 58, 62), min=0, max=255, doc="Asphalt.")
    marking_rgb: RGB = option((238, 238, 238), min=0, max=255, doc="Lane markings.")
    car_rgb: RGB = option((70, 140, 250), min=0, max=255,
                          doc="Any vehicle whose type id matches no entry of ``type_rgb``.")
    type_rgb: Mapping[str, RGB] = option(default_factory=_heavy_vehicle_prefixes, min=0, max=255,
                                         doc="Colour by vehicle type: a type id starting with a "
                                             "key (case-insensitive) gets its colour.")
    ego_rgb: RGB = option((235, 35, 35), min=0, max=255, doc="The ego vehicle.")
    marking_width_px: float = option(2.0, min=0.0, min_open=True,
                                     doc="Marking width in pixels: true-to-scale markings "
                                         "(~0.15 m) would vanish at 0.3 m/px.")
    dash_length_m: float = option(3.0, min=0.0, min_open=True,
                                  doc="Painted part of a dashed marking, in world metres.")
    dash_gap_m: float = option(9.0, min=0.0, doc="Gap between dashes, in world metres.")
    tile_cache_mb: float = option(64.0, min=0.0, min_open=True,
                                  doc="Memory the cached road tiles may use (at least the 4 tiles "
                                      "of one view are kept).")
    augment: Augmentation = option(default_factory=Augmentation,
                                   doc="Worn markings, noise, brightness, shadows, occluding "
                                       "vehicles (:mod:`lanesim.observe.augment`).")
    view: str = option("road_up", choices=VIEWS,
                       doc="How ``render()`` and video frames turn: ``road_up`` (the road's "
                           "direction up; a lane change moves the ego's box, not the scene) "
                           "or ``heading_up`` (the ego's heading up, as the observation image "
                           "and lane detection always use).")
    hud: bool = option(True,
                       doc="Draw the HUD (speed, target, lane, action, step/time, reward, "
                           "detection) on ``render()`` and video frames; never on "
                           "observations.")

    def __post_init__(self) -> None:
        check(self, "render options")


@dataclass(frozen=True)
class FrameView:
    """The ground a frame shows, when it is not the square ``size_px × metres_per_pixel``
    around the ego: the observation image's own extent and the ego's place in it."""

    across_m: float
    """Ground across the view direction (the frame's width)."""
    along_m: float
    """Ground along the view direction (the frame's height)."""
    ahead_fraction: float = 0.5
    """Share of ``along_m`` in front of the ego's centre (0.5: centred)."""


class BirdsEyeRenderer:
    """Renders ego-centred, heading-up RGB frames of one network (see the module doc).

    With a ``view``, the frame shows that ground instead (see :class:`FrameView`); the
    road is still rasterised at ``options.metres_per_pixel``, which should then be the
    finer of the view's two scales.
    """

    def __init__(self, network: RoadNetwork, options: RenderOptions | None = None,
                 tile_source: BirdsEyeRenderer | None = None,
                 view: FrameView | None = None) -> None:
        self.network = network
        self.options = options or RenderOptions()
        opt = self.options
        self.size_px = int(opt.size_px)
        self.metres_per_pixel = float(opt.metres_per_pixel)
        self.view = view
        # Frame scale per axis (u across, v along) and the ego's pixel: the square,
        # centred frame of the options unless a view says otherwise.
        if view is None:
            self._mpp_u = self._mpp_v = self.metres_per_pixel
            self._ego_u = self._ego_v = self.size_px / 2
        else:
            self._mpp_u = view.across_m / self.size_px
            self._mpp_v = view.along_m / self.size_px
            self._ego_u, self._ego_v = self.size_px / 2, self.size_px * view.ahead_fraction
        # The road layer must hold the view's diagonal in tile pixels at any rotation.
        diagonal_px = (self.size_px * math.sqrt(2) if view is None else
                       math.hypot(view.across_m, view.along_m) / self.metres_per_pixel)
        # Road tiles drawn by a renderer of a finer, whole-number scale, averaged down.
        self.tiles = RoadTiles(network, opt, diagonal_px,
                               tile_source.tiles if tile_source is not None else None)
        self.tile_px = self.tiles.tile_px
        self._type_colour: dict[str, RGB] = {}
        self._ego_quads: dict[tuple[float, float], np.ndarray] = {}
        self._occluder_lines: np.ndarray | None = None
        self._placed: dict[tuple[int, int], tuple] = {}  # prefetch(): vehicles to draw
        self.reseed(opt.augment.seed)

    def reseed(self, seed: int) -> None:
        """Restart the per-frame augmentation from ``seed`` (the wear pattern stays)."""
        self._rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 1])

    def draw_road_tiles(self) -> int:
        """Draw the whole road's tiles now (:meth:`RoadTiles.draw_road`): a long run or a
        benchmark then starts with none left to draw; return how many were drawn."""
        return self.tiles.draw_road()

    @property
    def cached_tile_count(self) -> int:
        """Road tiles held in the cache now (bounded by ``options.tile_cache_mb``)."""
        return self.tiles.cached_tile_count

    # -- transforms ----------------------------------------------------------

    @property
    def ego_pixel(self) -> tuple[float, float]:
        """The ego centre's (u, v) in the frame: ``(W/2, H/2)`` unless a view moves it."""
        return self._ego_u, self._ego_v

    @property
    def metres_per_pixel_uv(self) -> tuple[float, float]:
        """Ground per frame pixel across (u) and along (v) the view direction."""
        return self._mpp_u, self._mpp_v

    def world_to_pixel(self, points_xy_m: np.ndarray, ego: EgoState,
                       view_heading_deg: float | None = None) -> np.ndarray:
        """World points (n, 2) in metres → frame pixel coordinates (n, 2) as (u, v) floats.

        The same transform the frame is drawn with: ``u`` right, ``v`` down,
        integer values at pixel centres, the ego's centre at :attr:`ego_pixel`
        (``(W/2, H/2)``), its heading up (or ``view_heading_deg`` up, as
        :meth:`render` takes it).
        """
        cx, cy = ego.centre_m
        return self._to_pixel(np.asarray(points_xy_m, dtype=float), cx, cy,
                              math.radians(_view_deg(ego, view_heading_deg)))

    def pixel_to_world(self, points_px: np.ndarray, ego: EgoState,
                       view_heading_deg: float | None = None) -> np.ndarray:
        """Inverse of :meth:`world_to_pixel`: (n, 2) pixel (u, v) → (n, 2) world metres."""
        points_px = np.asarray(points_px, dtype=float).reshape(-1, 2)
        cx, cy = ego.centre_m
        heading = math.radians(_view_deg(ego, view_heading_deg))
        sin, cos = math.sin(heading), math.cos(heading)
        right_m = (points_px[:, 0] - self._ego_u) * self._mpp_u
        ahead_m = (self._ego_v - points_px[:, 1]) * self._mpp_v
        # World = centre + right·(cos, -sin) + ahead·(sin, cos)  (SUMO: 0° north, clockwise).
        return np.stack([cx + right_m * cos + ahead_m * sin,
                         cy - right_m * sin + ahead_m * cos], axis=1)

    def _to_pixel(self, xy: np.ndarray, cx: float, cy: float, heading: float) -> np.ndarray:
        shape = xy.shape
        xy = xy.reshape(-1, 2)
        sin, cos = math.sin(heading), math.cos(heading)
        dx, dy = xy[:, 0] - cx, xy[:, 1] - cy
        out = np.empty(xy.shape)
        out[:, 0] = self._ego_u + (dx * cos - dy * sin) * (1.0 / self._mpp_u)
        out[:, 1] = self._ego_v - (dx * sin + dy * cos) * (1.0 / self._mpp_v)
        return out.reshape(shape)

    # -- the frame -----------------------------------------------------------

    def render(self, ego: EgoState, neighbours: Neighbours | None = None,
               view_heading_deg: float | None = None) -> np.ndarray:
        """The full-resolution RGB frame (size, size, 3) uint8 for this ego and its neighbours.

        The view points where the ego heads (``heading_up``), or, with
        ``view_heading_deg`` (SUMO's angle convention), that way up: given the
        road's direction it is the ``road_up`` view, where a lane change moves
        the ego sideways and turns only its own box, not the scene.
        """
        size = self.size_px
        cx, cy = ego.centre_m
        heading = math.radians(_view_deg(ego, view_heading_deg))
        sin, cos = math.sin(heading), math.cos(heading)
        # Frame pixel (u, v) → global raster pixel (world x / mpp, -world y / mpp):
        # rotated, and scaled per axis where a view's scales differ from the road's.
        ppm = 1.0 / self.metres_per_pixel
        scale_u, scale_v = self._mpp_u / self.metres_per_pixel, self._mpp_v / self.metres_per_pixel
        cos_u, sin_u, cos_v, sin_v = cos * scale_u, sin * scale_u, cos * scale_v, sin * scale_v
        eu, ev = self._ego_u, self._ego_v
        gx0 = cx * ppm - eu * cos_u + ev * sin_v
        gy0 = -cy * ppm - eu * sin_u - ev * cos_v
        # The view's corners (one pixel of margin) in global raster pixels: plain
        # floats, since numpy's per-call cost is most of a small frame's budget.
        corners = ((-1.0, -1.0), (size, -1.0), (-1.0, size), (size, size))
        gx_min = min(gx0 + u * cos_u - v * sin_v for u, v in corners)
        gy_min = min(gy0 + u * sin_u + v * cos_v for u, v in corners)
        key = (math.floor(gx_min / self.tile_px), math.floor(gy_min / self.tile_px))
        mosaic = self.tiles.mosaic_at(key)
        ox, oy = key[0] * self.tile_px, key[1] * self.tile_px
        to_mosaic = np.array([[cos_u, -sin_v, gx0 - ox], [sin_u, cos_v, gy0 - oy]])
        frame = cv2.warpAffine(mosaic, to_mosaic, (size, size),
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT,
                               borderValue=self.options.background_rgb)
        if neighbours is not None and len(neighbours):
            self._draw_vehicles(frame, neighbours, cx, cy, heading, ego, view_heading_deg)
        aug = self.options.augment
        if aug.occluders:
            self._draw_occluders(frame, cx, cy, heading)
        self._draw_ego(frame, ego, heading)
        if aug.per_frame:  # worn markings are in the tiles (_road_polygons)
            frame = apply_frame_effects(frame, aug, self._rng)
        return frame

    def _draw_occluders(self, frame: np.ndarray, cx: float, cy: float, heading: float) -> None:
        if self._occluder_lines is None:
            self._occluder_lines = line_samples([b.points for b in self.network.boundaries])
        view = self.view
        reach = (self.size_px * self.metres_per_pixel / 2 if view is None else
                 max(view.across_m / 2, view.along_m * max(view.ahead_fraction,
                                                           1 - view.ahead_fraction)))
        truck_rgb = self._colour_of("truck")
        for quad, truck in occluder_quads(self._occluder_lines, (cx, cy), reach,
                                          self.options.augment.occluders, self._rng):
            px = self._to_pixel(quad, cx, cy, heading)
            cv2.fillConvexPoly(frame, np.rint(px * _ONE).astype(np.int32),
                               truck_rgb if truck else self.options.car_rgb, cv2.LINE_AA, _SHIFT)

    def prefetch(self, pairs: list[tuple[EgoState, Neighbours | None]]) -> None:
        """Place the vehicles of many egos' frames at once (one SUMO with many egos): the
        next :meth:`render` of each (ego, neighbours) pair, the very objects, in its own
        heading-up view, draws them from here. One vectorised pass over every ego's
        vehicles instead of a dozen small numpy calls per frame; the frames equal
        :meth:`render`'s. Placements not drawn are dropped at the next prefetch."""
        self._placed = {}
        pairs = [(ego, nb) for ego, nb in pairs if nb is not None and len(nb)]
        if not pairs:
            return
        counts = [len(nb) for _, nb in pairs]
        owner = np.repeat(np.arange(len(pairs)), counts)
        heading = np.array([math.radians(ego.angle_deg) for ego, _ in pairs])
        sin = np.array([math.sin(h) for h in heading])  # as render(): math, not numpy
        cos = np.array([math.cos(h) for h in heading])
        cx = np.array([ego.centre_m[0] for ego, _ in pairs])
        cy = np.array([ego.centre_m[1] for ego, _ in pairs])
        fixed, seen = self._vehicle_quads(
            np.concatenate([nb.angle_deg for _, nb in pairs]),
            np.concatenate([nb.front_xy_m for _, nb in pairs]),
            np.concatenate([nb.length_m for _, nb in pairs]),
            np.concatenate([nb.width_m for _, nb in pairs]),
            cx[owner], cy[owner], heading[owner], sin[owner], cos[owner])
        start = 0
        for (ego, nb), n in zip(pairs, counts, strict=True):
            self._placed[id(ego), id(nb)] = (ego, nb, fixed[start:start + n],
                                             seen[start:start + n])
            start += n

    def _vehicle_quads(self, angle_deg, front_xy_m, length_m, width_m, cx, cy, heading,
                       sin, cos) -> tuple[np.ndarray, np.ndarray]:
        """Vehicles' corners in frame pixels (fixed point, (n, 4, 2) int32) and which
        reach into the frame. The view's centre and heading (with its sin and cos) are
        floats, or arrays with a value per vehicle (many egos' frames at once)."""
        ppm_u, ppm_v = 1.0 / self._mpp_u, 1.0 / self._mpp_v
        # Everything in frame pixels: the vehicle's heading relative to the ego's
        # gives its axes there (ahead = (sin, -cos), right = (cos, sin), v down),
        # each component at its axis' scale.
        rel = np.radians(angle_deg) - heading
        sin_rel, cos_rel = np.sin(rel), np.cos(rel)
        dx, dy = front_xy_m[:, 0] - cx, front_xy_m[:, 1] - cy
        front_px = np.empty(front_xy_m.shape)
        front_px[:, 0] = self._ego_u + (dx * cos - dy * sin) * ppm_u
        front_px[:, 1] = self._ego_v - (dx * sin + dy * cos) * ppm_v
        # Corners in drawing order: front-left, front-right, back-right, back-left
        # (the front point is the centre + ahead).
        ahead = np.empty(front_px.shape)
        ahead[:, 0] = sin_rel * (length_m * (ppm_u / 2))
        ahead[:, 1] = -cos_rel * (length_m * (ppm_v / 2))
        right = np.empty(front_px.shape)
        right[:, 0] = cos_rel * (width_m * (ppm_u / 2))
        right[:, 1] = sin_rel * (width_m * (ppm_v / 2))
        quads = (front_px[:, None, :] + _AHEAD_STEPS[:, None] * ahead[:, None, :]
                 + _RIGHT_STEPS[:, None] * right[:, None, :])
        fixed = np.rint(quads * _ONE).astype(np.int32)
        # Only the vehicles whose box reaches into the frame (an anti-aliased edge
        # reaches a pixel beyond the box): the context range is wider than the view.
        low, high = fixed.min(axis=1), fixed.max(axis=1)
        edge = 2 * _ONE
        limit = self.size_px * _ONE + edge  # the frame is square: the same (u, v) limits
        seen = ((high >= -edge) & (low < limit)).all(axis=1)
        return fixed, seen

    def _draw_vehicles(self, frame: np.ndarray, nb: Neighbours, cx: float, cy: float,
                       heading: float, ego: EgoState, view_heading_deg: float | None) -> None:
        placed = self._placed.pop((id(ego), id(nb)), None)
        if placed is not None and placed[0] is ego and placed[1] is nb \
                and view_heading_deg is None:
            fixed, seen = placed[2], placed[3]
        else:
            fixed, seen = self._vehicle_quads(
                np.asarray(nb.angle_deg), np.asarray(nb.front_xy_m, dtype=float).reshape(-1, 2),
                np.asarray(nb.length_m), np.asarray(nb.width_m), cx, cy, heading,
                math.sin(heading), math.cos(heading))
        colour_of = self._colour_of
        for i in np.flatnonzero(seen).tolist():
            # One call per vehicle: a single fillPoly over overlapping vehicles
            # (a collision) would cut holes where they overlap (even-odd fill).
            cv2.fillConvexPoly(frame, fixed[i], colour_of(nb.type_ids[i]), cv2.LINE_AA, _SHIFT)

    def _draw_ego(self, frame: np.ndarray, ego: EgoState, view_heading: float) -> None:
        yaw = math.radians(ego.angle_deg) - view_heading
        if abs(math.sin(yaw)) > 1e-6 or math.cos(yaw) < 0:  # road_up: the ego's own yaw shows
            ppm = np.array([1.0 / self._mpp_u, 1.0 / self._mpp_v])
            ahead = np.array([math.sin(yaw), -math.cos(yaw)]) * ego.length_m * ppm / 2
            right = np.array([math.cos(yaw), math.sin(yaw)]) * ego.width_m * ppm / 2
            centre = np.array([self._ego_u, self._ego_v])
            corners = np.array([centre + ahead - right, centre + ahead + right,
                                centre - ahead + right, centre - ahead - right])
            cv2.fillConvexPoly(frame, np.rint(corners * _ONE).astype(np.int32),
                               self.options.ego_rgb, cv2.LINE_AA, _SHIFT)
            return
        # Heading up and placed by definition: an upright rectangle around the ego pixel.
        quad = self._ego_quads.get((ego.length_m, ego.width_m))
        if quad is None:
            eu, ev = self._ego_u, self._ego_v
            hl = ego.length_m / 2 / self._mpp_v
            hw = ego.width_m / 2 / self._mpp_u
            corners = np.array([[eu - hw, ev - hl], [eu + hw, ev - hl],
                                [eu + hw, ev + hl], [eu - hw, ev + hl]])
            quad = self._ego_quads[ego.length_m, ego.width_m] = np.rint(
                corners * _ONE).astype(np.int32)
        cv2.fillConvexPoly(frame, quad, self.options.ego_rgb, cv2.LINE_AA, _SHIFT)

    def _colour_of(self, type_id: str) -> RGB:
        colour = self._type_colour.get(type_id)
        if colour is None:
            lowered = type_id.lower()
            colour = next((rgb for prefix, rgb in self.options.type_rgb.items()
                           if lowered.startswith(prefix.lower())), self.options.car_rgb)
            self._type_colour[type_id] = colour
        return colour

def observation_renderer(network: RoadNetwork, full: RenderOptions, size_px: int,
                         across_m: float = 0.0, along_m: float = 0.0,
                         ahead_fraction: float = 0.5) -> BirdsEyeRenderer:
    """A renderer of the observation image itself, ``size_px`` square.

    By default it shows the ``full`` frame's ground, ego centred; ``across_m`` and
    ``along_m`` (0: the full frame's) give it its own extent per axis, and
    ``ahead_fraction`` the share of ``along_m`` in front of the ego. It is drawn
    directly at the small size (markings keep their width on the ground), so an
    observation costs a small warp instead of a full frame and a downsampling.
    """
    full_m = full.size_px * full.metres_per_pixel
    view = None
    if across_m in (0.0, full_m) and along_m in (0.0, full_m) and ahead_fraction == 0.5:
        scale = full.size_px / size_px  # the full frame's ground, as it has always been drawn
    else:
        view = FrameView(across_m or full_m, along_m or full_m, ahead_fraction)
        # The road is rasterised at the finer of the two axes' scales.
        scale = min(view.across_m, view.along_m) / size_px / full.metres_per_pixel
    small = dataclasses.replace(full, size_px=size_px,
                                metres_per_pixel=full.metres_per_pixel * scale,
                                marking_width_px=full.marking_width_px / scale)
    if scale != round(scale) or scale < 2:
        return BirdsEyeRenderer(network, small, view=view)
    # The road comes from tiles of the full scale averaged down (made once, cached);
    # the vehicles are drawn at the small scale.
    return BirdsEyeRenderer(network, small, tile_source=BirdsEyeRenderer(network, full),
                            view=view)


def _view_deg(ego: EgoState, view_heading_deg: float | None) -> float:
    return ego.angle_deg if view_heading_deg is None else view_heading_deg


def gray(frame_rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2GRAY)


def observation_image(frame_rgb: np.ndarray, size_px: int = 80) -> np.ndarray:
    """The observation's grayscale image: the RGB frame averaged down to (size, size) uint8."""
    gray = cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2GRAY)
    if gray.shape[0] == size_px and gray.shape[1] == size_px:
        return gray
    return cv2.resize(gray, (size_px, size_px), interpolation=cv2.INTER_AREA)
