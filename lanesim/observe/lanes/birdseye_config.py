"""Every number of the bird's-eye lane detector, in one typed config.

Its own module so that the detector (:mod:`~lanesim.observe.lanes.birdseye`) and
the boundary grouping it calls (:mod:`~lanesim.observe.lanes.grouping`) both read
it without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass

from lanesim.core.config import option
from lanesim.observe.lanes.frontend import FrontEndConfig


@dataclass(frozen=True)
class BirdsEyeConfig(FrontEndConfig):
    """Every parameter of the bird's-eye detector (defaults fit lanesim's 320 px frames).

    Blur, Canny, the region of interest (the whole frame) and the Hough votes
    come from :class:`~lanesim.observe.lanes.frontend.FrontEndConfig`.
    """

    metres_per_pixel: float = option(0.3125, min=0.0, min_open=True,
                                     doc="Scale of the frames (the renderer's): turns pixels into "
                                         "metres.")
    ego_mask_m: tuple[float, float] = option((5.5, 2.4),
                                             doc="(length, width) of the box around the ego's "
                                                 "centre left out; (0, 0) keeps it.")
    marking_filter: bool = option(True,
                                  doc="Keep only edges next to a thin bright ridge (paint), "
                                      "dropping vehicles and shadows.")
    ridge_offset_px: int = option(3,
                                  doc="A ridge pixel is brighter than the pixels this far to its "
                                      "left and right.")
    ridge_min_gray: int = option(20, doc="... by at least this many gray levels.")
    both_paint_edges: bool = option(False,
                                    doc="Keep the edges on both sides of the paint, not just its "
                                        "left side: a little more robust on worn paint, but "
                                        "twice the Hough work (one edge places a line as "
                                        "well).")
    hough_min_line_length_px: int = option(4,
                                           doc="Shortest segment kept (a 3 m dash is ~10 px at "
                                               "0.3125 m/px).")
    hough_max_line_gap_px: int = option(3, doc="Largest gap bridged within one segment.")
    max_angle_deg: float = option(35.0, min=0.0, min_open=True, max=90.0, max_open=True,
                                  doc="Segments leaning further than this from the frame's "
                                      "vertical are not lane lines.")
    snap_px: int = option(4,
                          doc="An edge point moves up to this far towards its bright side, onto "
                              "the paint's centre.")
    seed_rows: tuple[float, ...] = option((0.5, 0.25, 0.75, 0.1, 0.9),
                                          doc="Rows (fractions of H) where seeds are looked for, "
                                              "in order; the ego's row first.")
    seed_band_px: int = option(80,
                               doc="Height of the band of rows whose column histogram gives the "
                                   "seeds.")
    seed_min_points: int = option(10, doc="Points a histogram peak needs to become a seed.")
    min_separation_m: float = option(1.5, doc="Two seeds closer than this are one boundary.")
    window_height_px: int = option(20, min=2, doc="Sliding-window height.")
    window_margin_px: float = option(4.0, min=0.0, min_open=True,
                                     doc="Half-width of a sliding window around its predicted "
                                         "centre.")
    window_min_points: int = option(3,
                                    doc="Points a window needs to re-centre; fewer and it coasts "
                                        "on its trend.")
    max_missed_windows: int = option(7,
                                     doc="A search stops after this many windows in a row without "
                                         "points (dash gaps, occlusion).")
    poly_degree: int = option(2, min=1, max=3,
                              doc="Degree of the fitted ``u(v)``; boundaries shorter than "
                                  "``straight_below_px`` get 1.")
    straight_below_px: int = option(80,
                                    doc="Boundaries spanning fewer rows are fitted with a "
                                        "straight line.")
    inlier_px: float = option(1.5, doc="After the first fit, refit on the points this close to it.")
    parallel_share: float = option(0.9,
                                   doc="A line takes the road's shape (shifted) if that keeps "
                                       "this share of its own fit's inliers.")
    extrapolate_px: int = option(40,
                                 doc="A fit reaches this many rows past its last point (towards "
                                     "the frame's edge).")
    min_length_m: float = option(10.0, doc="Shorter boundaries are dropped.")
    solid_coverage: float = option(0.5, min=0.0, min_open=True, max=1.0,
                                   doc="A boundary with paint on at least this share of its rows "
                                       "is solid.")
    dashed_coverage: float = option(0.25,
                                    doc="The share a dashed line is expected to show (3 m paint, "
                                        "9 m gap); for confidence.")
    lane_width_m: tuple[float, float] = option((2.3, 5.0),
                                               doc="Plausible lane widths; outside them "
                                                   "confidence drops.")
    duplicate_px: float = option(2.0,
                                 doc="Two fits closer than this (mean distance over the rows both "
                                     "reach, compared every 8 rows) are one boundary.")
    sample_step_px: int = option(8, min=1,
                                 doc="Row step of the sampled ``points_px`` / ``points_m`` of "
                                     "each boundary.")
