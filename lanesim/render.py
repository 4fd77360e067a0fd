"""Bird's-eye frames of the ego's neighbourhood, drawn from the network's true geometry.

:class:`BirdsEyeRenderer` turns an :class:`~lanesim.sumo.EgoState` and its
:class:`~lanesim.sumo.Neighbours` into a full-resolution RGB frame: ego centred,
ego heading up, road surface (normal and internal junction lanes, so merges and
lane drops look continuous), lane markings dashed or solid as
:attr:`RoadNetwork.boundaries <lanesim.network.RoadNetwork.boundaries>` says,
and vehicles as oriented rectangles coloured by type with the ego highlighted.
The road never changes, so it is rasterised once at render scale into
world-aligned square tiles (built lazily, kept in a bounded LRU cache); a frame
is one ``cv2.warpAffine`` out of the 2×2 mosaic of tiles under the view, plus
the vehicles. Lane detection scores itself against the network's lanes through
:meth:`BirdsEyeRenderer.world_to_pixel`, which is the frame's own transform.
Pure numpy/OpenCV: no SUMO, no display.

Pixel convention (OpenCV's): column ``u`` grows right, row ``v`` grows down,
integer coordinates are pixel centres (``frame[v, u]``), and the ego's centre
is at ``(W/2, H/2)``. A point ``f`` metres ahead of the ego's centre and ``s``
metres to its right is at ``u = W/2 + s/mpp``, ``v = H/2 - f/mpp``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field

import cv2
import numpy as np

from lanesim.augment import (
    Augmentation,
    apply_frame_effects,
    line_samples,
    occluder_quads,
    wear_pieces,
)
from lanesim.config import check_values
from lanesim.errors import LanesimError
from lanesim.network import RoadNetwork, offset_polyline
from lanesim.sumo import EgoState, Neighbours

RGB = tuple[int, int, int]
#: View orientations of render() and video frames.
VIEWS = ("road_up", "heading_up")

#: Fractional bits of the fixed-point coordinates handed to OpenCV's fill calls.
_SHIFT = 4
_ONE = 1 << _SHIFT


def _heavy_vehicle_prefixes() -> dict[str, RGB]:
    truck = (245, 170, 35)
    return {"truck": truck, "bus": truck, "coach": truck, "trailer": truck,
            "delivery": truck}


@dataclass(frozen=True)
class RenderOptions:
    """How a frame looks, and what augmentation makes it harder (off by default)."""

    size_px: int = 320
    """Frame side in pixels (frames are square)."""
    metres_per_pixel: float = 0.3125
    """Render scale; 0.3125 m/px shows 100 m × 100 m at 320 px."""
    background_rgb: RGB = (92, 124, 78)
    """Off-road ground."""
    road_rgb: RGB = (58, 58, 62)
    """Asphalt."""
    marking_rgb: RGB = (238, 238, 238)
    """Lane markings."""
    car_rgb: RGB = (70, 140, 250)
    """Any vehicle whose type id matches no entry of ``type_rgb``."""
    type_rgb: Mapping[str, RGB] = field(default_factory=_heavy_vehicle_prefixes)
    """Colour by vehicle type: a type id starting with a key (case-insensitive) gets its colour."""
    ego_rgb: RGB = (235, 35, 35)
    """The ego vehicle."""
    marking_width_px: float = 2.0
    """Marking width in pixels: true-to-scale markings (~0.15 m) would vanish at 0.3 m/px."""
    dash_length_m: float = 3.0
    """Painted part of a dashed marking, in world metres."""
    dash_gap_m: float = 9.0
    """Gap between dashes, in world metres."""
    tile_cache_mb: float = 64.0
    """Memory the cached road tiles may use (at least the 4 tiles of one view are kept)."""
    augment: Augmentation = field(default_factory=Augmentation)
    """Worn markings, noise, brightness, shadows, occluding vehicles (:mod:`lanesim.augment`)."""
    view: str = "road_up"
    """How ``render()`` and video frames turn: ``road_up`` (the road's direction up; a lane
    change moves the ego's box, not the scene) or ``heading_up`` (the ego's heading up, as
    the observation image and lane detection always use)."""
    hud: bool = True
    """Draw the HUD (speed, target, lane, action, step/time, reward, detection) on
    ``render()`` and video frames; never on observations."""

    def __post_init__(self) -> None:
        checks = [
            ("size_px", self.size_px >= 8, "at least 8"),
            ("metres_per_pixel", self.metres_per_pixel > 0, "positive"),
            ("marking_width_px", self.marking_width_px > 0, "positive"),
            ("dash_length_m", self.dash_length_m > 0, "positive"),
            ("dash_gap_m", self.dash_gap_m >= 0, "zero or more"),
            ("tile_cache_mb", self.tile_cache_mb > 0, "positive"),
            ("view", self.view in VIEWS, f"one of {', '.join(VIEWS)}"),
        ]
        check_values("render options", self, checks)
        colours = {"background_rgb": self.background_rgb, "road_rgb": self.road_rgb,
                   "marking_rgb": self.marking_rgb, "car_rgb": self.car_rgb,
                   "ego_rgb": self.ego_rgb,
                   **{f"type_rgb[{k!r}]": v for k, v in self.type_rgb.items()}}
        for name, rgb in colours.items():
            if len(rgb) != 3 or not all(0 <= int(c) <= 255 for c in rgb):
                raise LanesimError(f"render options: {name}", f"bad colour {rgb!r}",
                                   "give three integers 0-255 (R, G, B)")


def _strip_polygon(centre_line: np.ndarray, width: float) -> np.ndarray:
    """Outline of a band of ``width`` around a polyline: left side out, right side back."""
    left = offset_polyline(centre_line, width / 2)
    right = offset_polyline(centre_line, -width / 2)
    return np.concatenate([left, right[::-1]])


def _dash_pieces(points: np.ndarray, dash_m: float, gap_m: float) -> list[np.ndarray]:
    """Cut a polyline into dashes; the pattern starts at the line's first point.

    Phase from the line's own start ties the dashes to the world, so they scroll
    with the road rather than sticking to the view.
    """
    seg_len = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = float(arc[-1])
    pieces = []
    start = 0.0
    while start < total:
        end = min(start + dash_m, total)
        inner = (arc > start) & (arc < end)
        s = np.concatenate([[start], arc[inner], [end]])
        pieces.append(np.stack([np.interp(s, arc, points[:, 0]),
                                np.interp(s, arc, points[:, 1])], axis=1))
        start += dash_m + gap_m
    return pieces


def _length_m(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0


def _bbox(polygon: np.ndarray) -> tuple[float, float, float, float]:
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


class _PolygonSet:
    """Polygons in global raster pixels with their bounding boxes, for per-tile culling.

    ``strength`` (0..1 per polygon, default 1) is how much of the fill colour it
    lays down: worn paint.
    """

    def __init__(self, polygons: list[np.ndarray], strength: list[float] | None = None) -> None:
        self.polygons = polygons
        self.boxes = (np.array([_bbox(p) for p in polygons]) if polygons
                      else np.zeros((0, 4)))
        self.strength = strength if strength is not None else [1.0] * len(polygons)
        # Wider than tall: mostly horizontal edges, which OpenCV's anti-aliased fill
        # snaps to whole rows; these are filled transposed (see _paint).
        self.flat = [(b[2] - b[0]) > (b[3] - b[1]) for b in self.boxes]

    def within(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        b = self.boxes
        return np.flatnonzero((b[:, 0] <= x1) & (b[:, 2] >= x0) & (b[:, 1] <= y1)
                              & (b[:, 3] >= y0))


#: Road-tile caches by (network, options, supersampled); the least recent go first.
_TILE_CACHES: OrderedDict[tuple, OrderedDict] = OrderedDict()
_MAX_TILE_CACHES = 8


def _mtime_ns(path) -> int:
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return 0


def _shared_tiles(key: tuple) -> OrderedDict:
    cache = _TILE_CACHES.get(key)
    if cache is None:
        cache = _TILE_CACHES[key] = OrderedDict()
        if len(_TILE_CACHES) > _MAX_TILE_CACHES:
            _TILE_CACHES.popitem(last=False)
    _TILE_CACHES.move_to_end(key)
    return cache


class BirdsEyeRenderer:
    """Renders ego-centred, heading-up RGB frames of one network (see the module doc)."""

    def __init__(self, network: RoadNetwork, options: RenderOptions | None = None,
                 tile_source: BirdsEyeRenderer | None = None) -> None:
        self.network = network
        # Road tiles drawn by a renderer of a finer, whole-number scale, averaged down.
        self._tile_source = tile_source
        self._supersample = 1 if tile_source is None else round(
            self.options_scale(options, tile_source))
        self.options = options or RenderOptions()
        opt = self.options
        self.size_px = int(opt.size_px)
        self.metres_per_pixel = float(opt.metres_per_pixel)
        # A tile must hold the rotated view's bounding box (its diagonal at 45°) plus
        # the interpolation margin, so that any view falls within a 2×2 block of tiles.
        need_px = math.ceil(self.size_px * math.sqrt(2)) + 4
        self.tile_px = 256 * math.ceil(need_px / 256)
        tile_bytes = self.tile_px * self.tile_px * 3
        self._max_tiles = max(4, int(opt.tile_cache_mb * 2**20 // tile_bytes))
        # Shared by every renderer of the same road drawn the same way in this
        # process: a new env (an evaluation env, the next batch task) starts warm.
        # (The file's mtime is in the key: a network rebuilt in place is drawn anew.)
        self._tiles = _shared_tiles((str(network.path), _mtime_ns(network.path), repr(opt),
                                     tile_source is not None))
        self._blank = np.empty((self.tile_px, self.tile_px, 3), np.uint8)
        self._blank[:] = opt.background_rgb
        self._blank.flags.writeable = False  # shared by every tile with no road on it
        self._mosaic = np.empty((2 * self.tile_px, 2 * self.tile_px, 3), np.uint8)
        self._mosaic_key: tuple[int, int] | None = None
        self._road, self._markings = self._road_polygons()
        self._type_colour: dict[str, RGB] = {}
        self._ego_quads: dict[tuple[float, float], np.ndarray] = {}
        self._occluder_lines: np.ndarray | None = None
        self.reseed(opt.augment.seed)

    @staticmethod
    def options_scale(options: RenderOptions | None, finer: BirdsEyeRenderer) -> float:
        return (options or RenderOptions()).metres_per_pixel / finer.metres_per_pixel

    def reseed(self, seed: int) -> None:
        """Restart the per-frame augmentation from ``seed`` (the wear pattern stays)."""
        self._rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 1])

    @property
    def cached_tile_count(self) -> int:
        """Road tiles held in the cache now (bounded by ``options.tile_cache_mb``).

        Tiles with no road on them are not stored: they all share one blank tile.
        """
        return len(self._tiles)

    # -- transforms ----------------------------------------------------------

    def world_to_pixel(self, points_xy_m: np.ndarray, ego: EgoState,
                       view_heading_deg: float | None = None) -> np.ndarray:
        """World points (n, 2) in metres → frame pixel coordinates (n, 2) as (u, v) floats.

        The same transform the frame is drawn with: ``u`` right, ``v`` down,
        integer values at pixel centres, the ego's centre at ``(W/2, H/2)``,
        its heading up (or ``view_heading_deg`` up, as :meth:`render` takes it).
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
        half = self.size_px / 2
        right_m = (points_px[:, 0] - half) * self.metres_per_pixel
        ahead_m = (half - points_px[:, 1]) * self.metres_per_pixel
        # World = centre + right·(cos, -sin) + ahead·(sin, cos)  (SUMO: 0° north, clockwise).
        return np.stack([cx + right_m * cos + ahead_m * sin,
                         cy - right_m * sin + ahead_m * cos], axis=1)

    def _to_pixel(self, xy: np.ndarray, cx: float, cy: float, heading: float) -> np.ndarray:
        shape = xy.shape
        xy = xy.reshape(-1, 2)
        sin, cos = math.sin(heading), math.cos(heading)
        dx, dy = xy[:, 0] - cx, xy[:, 1] - cy
        half, ppm = self.size_px / 2, 1.0 / self.metres_per_pixel
        u = half + (dx * cos - dy * sin) * ppm
        v = half - (dx * sin + dy * cos) * ppm
        return np.stack([u, v], axis=1).reshape(shape)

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
        # Frame pixel (u, v) → global raster pixel (world x / mpp, -world y / mpp).
        ppm, half = 1.0 / self.metres_per_pixel, size / 2
        gx0 = cx * ppm - half * cos + half * sin
        gy0 = -cy * ppm - half * sin - half * cos
        # The view's corners (one pixel of margin) in global raster pixels: plain
        # floats, since numpy's per-call cost is most of a small frame's budget.
        corners = ((-1.0, -1.0), (size, -1.0), (-1.0, size), (size, size))
        gx_min = min(gx0 + u * cos - v * sin for u, v in corners)
        gy_min = min(gy0 + u * sin + v * cos for u, v in corners)
        key = (math.floor(gx_min / self.tile_px), math.floor(gy_min / self.tile_px))
        mosaic = self._mosaic_at(key)
        ox, oy = key[0] * self.tile_px, key[1] * self.tile_px
        to_mosaic = np.array([[cos, -sin, gx0 - ox], [sin, cos, gy0 - oy]])
        frame = cv2.warpAffine(mosaic, to_mosaic, (size, size),
                               flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT,
                               borderValue=self.options.background_rgb)
        if neighbours is not None and len(neighbours):
            self._draw_vehicles(frame, neighbours, cx, cy, heading)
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
        reach = self.size_px * self.metres_per_pixel / 2
        truck_rgb = self._colour_of("truck")
        for quad, truck in occluder_quads(self._occluder_lines, (cx, cy), reach,
                                          self.options.augment.occluders, self._rng):
            px = self._to_pixel(quad, cx, cy, heading)
            cv2.fillConvexPoly(frame, np.rint(px * _ONE).astype(np.int32),
                               truck_rgb if truck else self.options.car_rgb, cv2.LINE_AA, _SHIFT)

    def _draw_vehicles(self, frame: np.ndarray, nb: Neighbours, cx: float, cy: float,
                       heading: float) -> None:
        ppm = 1.0 / self.metres_per_pixel
        # Everything in frame pixels: the vehicle's heading relative to the ego's
        # gives its axes there (ahead = (sin, -cos), right = (cos, sin), v down).
        rel = np.radians(nb.angle_deg) - heading
        sin_rel, cos_rel = np.sin(rel), np.cos(rel)
        half_len_px = nb.length_m * (ppm / 2)
        half_wid_px = nb.width_m * (ppm / 2)
        front_px = self._to_pixel(nb.front_xy_m, cx, cy, heading)
        ahead_u, ahead_v = sin_rel * half_len_px, -cos_rel * half_len_px
        right_u, right_v = cos_rel * half_wid_px, sin_rel * half_wid_px
        # Corners in drawing order: front-left, front-right, back-right, back-left
        # (the front point is the centre + ahead).
        fu, fv = front_px[:, 0], front_px[:, 1]
        bu, bv = fu - 2 * ahead_u, fv - 2 * ahead_v
        quads = np.stack([np.stack([fu - right_u, fu + right_u, bu + right_u, bu - right_u], 1),
                          np.stack([fv - right_v, fv + right_v, bv + right_v, bv - right_v], 1)],
                         2)
        fixed = np.rint(quads * _ONE).astype(np.int32)
        colour_of = self._colour_of
        for quad, type_id in zip(fixed, nb.type_ids, strict=True):
            # One call per vehicle: a single fillPoly over overlapping vehicles
            # (a collision) would cut holes where they overlap (even-odd fill).
            cv2.fillConvexPoly(frame, quad, colour_of(type_id), cv2.LINE_AA, _SHIFT)

    def _draw_ego(self, frame: np.ndarray, ego: EgoState, view_heading: float) -> None:
        yaw = math.radians(ego.angle_deg) - view_heading
        if abs(math.sin(yaw)) > 1e-6 or math.cos(yaw) < 0:  # road_up: the ego's own yaw shows
            half, ppm = self.size_px / 2, 1.0 / self.metres_per_pixel
            ahead = np.array([math.sin(yaw), -math.cos(yaw)]) * ego.length_m * ppm / 2
            right = np.array([math.cos(yaw), math.sin(yaw)]) * ego.width_m * ppm / 2
            centre = np.array([half, half])
            corners = np.array([centre + ahead - right, centre + ahead + right,
                                centre - ahead + right, centre - ahead - right])
            cv2.fillConvexPoly(frame, np.rint(corners * _ONE).astype(np.int32),
                               self.options.ego_rgb, cv2.LINE_AA, _SHIFT)
            return
        # Heading up and centred by definition: an upright rectangle around (W/2, H/2).
        quad = self._ego_quads.get((ego.length_m, ego.width_m))
        if quad is None:
            half = self.size_px / 2
            hl = ego.length_m / 2 / self.metres_per_pixel
            hw = ego.width_m / 2 / self.metres_per_pixel
            corners = np.array([[half - hw, half - hl], [half + hw, half - hl],
                                [half + hw, half + hl], [half - hw, half + hl]])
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

    # -- the road layer --------------------------------------------------------

    def _road_polygons(self) -> tuple[_PolygonSet, _PolygonSet]:
        """Road surface and marking outlines in global raster pixels, computed once."""
        opt, ppm = self.options, 1.0 / self.metres_per_pixel
        flip = np.array([ppm, -ppm])  # world metres → global raster pixels (y down)
        lanes = [lane for edge in self.network.edges.values() for lane in edge.lanes]
        lanes += self.network.internal_lanes
        # Internal lanes of straight-through junctions often have zero length: skip them.
        road = [_strip_polygon(lane.shape, lane.width_m) * flip
                for lane in lanes if lane.width_m > 0 and _length_m(lane.shape) > 1e-3]
        width_m = opt.marking_width_px * self.metres_per_pixel
        lines = []
        for boundary in self.network.boundaries:
            if _length_m(boundary.points) <= 1e-3:
                continue
            lines += (_dash_pieces(boundary.points, opt.dash_length_m, opt.dash_gap_m)
                      if boundary.dashed else [boundary.points])
        pieces = [(line, 1.0) for line in lines]
        if opt.augment.worn_markings > 0:
            # Drawn once into the tiles: the wear is fixed to the road, seeded.
            wear_rng = np.random.default_rng([int(opt.augment.seed) & 0xFFFFFFFF, 0])
            pieces = wear_pieces(lines, opt.augment.worn_markings, wear_rng)
        markings = _PolygonSet([_strip_polygon(line, width_m) * flip for line, _ in pieces],
                               [strength for _, strength in pieces])
        return _PolygonSet(road), markings

    def _mosaic_at(self, key: tuple[int, int]) -> np.ndarray:
        """The 2×2 block of tiles whose top-left tile is ``key``; rebuilt only when it moves."""
        if key != self._mosaic_key:
            t = self.tile_px
            for dj in (0, 1):
                for di in (0, 1):
                    self._mosaic[dj * t:(dj + 1) * t, di * t:(di + 1) * t] = \
                        self._tile(key[0] + di, key[1] + dj)
            self._mosaic_key = key
        return self._mosaic

    def _tile(self, ti: int, tj: int) -> np.ndarray:
        tile = self._tiles.get((ti, tj))
        if tile is not None:
            self._tiles.move_to_end((ti, tj))
            return tile
        tile = self._rasterise_tile(ti, tj)
        if tile is self._blank:
            return tile  # finding that out is cheap; caching it would crowd out real tiles
        self._tiles[(ti, tj)] = tile
        if len(self._tiles) > self._max_tiles:
            self._tiles.popitem(last=False)
        return tile

    def _rasterise_tile(self, ti: int, tj: int) -> np.ndarray:
        t = self.tile_px
        if self._tile_source is None:
            return self._rasterise(ti * t, tj * t, t, self._blank)
        # Drawn at the source's finer scale and averaged down, so that thin markings
        # look as they do in the full frame averaged down (drawn directly at this
        # scale, anti-aliasing would widen them to a whole pixel).
        k = self._supersample
        fine = self._tile_source._rasterise(ti * t * k, tj * t * k, t * k, None)
        if fine is None:
            return self._blank
        return cv2.resize(fine, (t, t), interpolation=cv2.INTER_AREA)

    def _rasterise(self, ox: int, oy: int, t: int, blank: np.ndarray | None) -> np.ndarray | None:
        """The road layer of the square of side ``t`` at global raster pixel (ox, oy);
        ``blank`` (or None) where no road touches it."""
        box = (ox - 2, oy - 2, ox + t + 2, oy + t + 2)
        road, marks = self._road.within(*box), self._markings.within(*box)
        if len(road) == 0 and len(marks) == 0:
            return blank
        # A plain memory copy: far quicker than filling RGB.
        tile = blank.copy() if blank is not None else np.empty((t, t, 3), np.uint8)
        if blank is None:
            tile[:] = self.options.background_rgb
        origin = np.array([ox, oy], dtype=float)
        # One fill call per polygon: lanes overlap at junctions, and a single call
        # over several polygons fills even-odd, leaving holes where they overlap.
        for i in road:
            pts = np.rint((self._road.polygons[i] - origin) * _ONE).astype(np.int32)
            cv2.fillPoly(tile, [pts], self.options.road_rgb, cv2.LINE_8, _SHIFT)
        if len(marks):
            self._paint(tile, marks, origin, t)
        return tile

    def _paint(self, tile: np.ndarray, marks: np.ndarray, origin: np.ndarray, t: int) -> None:
        """Lay the markings on a tile through a coverage mask, at sub-pixel accuracy.

        OpenCV's anti-aliased fill is exact across columns but snaps an edge that
        runs along a row to the whole row, which put paint on east-west roads up
        to half a pixel off. Polygons wider than tall are therefore filled in a
        transposed mask, where their long edges run down the columns.
        """
        markings = self._markings
        # Only the window the markings cover: a road crosses a tile as a narrow band.
        box = markings.boxes[marks]
        x0, y0 = (max(int(math.floor(v)) - 2, 0) for v in box[:, :2].min(axis=0) - origin)
        x1, y1 = (min(int(math.ceil(v)) + 3, t) for v in box[:, 2:].max(axis=0) - origin)
        if x1 <= x0 or y1 <= y0:
            return
        corner = origin + np.array([x0, y0])
        cover = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cover_t = np.zeros((x1 - x0, y1 - y0), np.uint8)
        for i in marks:
            pts = np.rint((markings.polygons[i] - corner) * _ONE).astype(np.int32)
            level = round(255 * markings.strength[i])
            if markings.flat[i]:
                cv2.fillPoly(cover_t, [pts[:, ::-1].copy()], level, cv2.LINE_AA, _SHIFT)
            else:
                cv2.fillPoly(cover, [pts], level, cv2.LINE_AA, _SHIFT)
        np.maximum(cover, cover_t.T, out=cover)
        window = tile[y0:y1, x0:x1]
        painted = np.nonzero(cover)
        alpha = cover[painted].astype(np.float32)[:, None] / 255.0
        under = window[painted].astype(np.float32)
        paint = np.asarray(self.options.marking_rgb, np.float32)
        window[painted] = np.rint(under + (paint - under) * alpha).astype(np.uint8)


def observation_renderer(network: RoadNetwork, full: RenderOptions,
                         size_px: int) -> BirdsEyeRenderer:
    """A renderer of the observation image itself: the full frame's view at ``size_px``.

    The same ground extent as the ``full`` frame, drawn directly at the small
    size (markings keep their look: their width scales with the frame), so an
    observation costs a small warp instead of a full frame and a downsampling.
    """
    scale = full.size_px / size_px
    small = dataclasses.replace(full, size_px=size_px,
                                metres_per_pixel=full.metres_per_pixel * scale,
                                marking_width_px=full.marking_width_px / scale)
    if scale != round(scale) or scale < 2:
        return BirdsEyeRenderer(network, small)
    # The road comes from tiles of the full scale averaged down (made once, cached);
    # the vehicles are drawn at the small scale.
    return BirdsEyeRenderer(network, small, tile_source=BirdsEyeRenderer(network, full))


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
