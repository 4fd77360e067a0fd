"""``lanesim detect``: lane detection on episode frames, or on your own images and videos.

``lanesim detect SCENARIO --frames N --out DIR`` drives the scenario (SUMO's
own driver by default, lane changes included), runs the bird's-eye detector on
N decisions' frames and scores each one against the network's true lanes.
It writes ``DIR/frames.csv`` (one row per frame), ``DIR/summary.csv`` (accuracy,
FP and FN rates at 0.5 m and at TuSimple's 20 px @ 1280, ego-lane-index accuracy,
offset error, ms per frame) and ``DIR/overlays/frame_NNNNN.png`` (detected
boundaries magenta, the true ones a thin green line on top). ``--augment`` renders honest
frames: worn paint, noise, brightness, shadows, occluding vehicles.

``lanesim detect IMAGE_OR_VIDEO --out FILE`` runs the classic pipeline on an
ordinary forward-camera picture or clip: a region-of-interest triangle
(``--roi x1,y1,x2,y2,x3,y3`` in pixels, default from the frame size), the left
and right lane lines averaged and extrapolated, blended over the image into
FILE, and their end points in ``FILE`` with the suffix ``.csv``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

from lanesim.cli.common import (
    finite_float,
    positive_int,
    seed_number,
)
from lanesim.core.atomic import atomic_open, atomic_path, check_output_folder, make_output_folder
from lanesim.core.errors import LanesimError
from lanesim.core.tables import format_table

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm"}
VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg"}
SUMMARY_COLUMNS = ["accuracy", "fp_rate", "fn_rate", "accuracy_tusimple", "ego_lane_accuracy",
                   "offset_error_m", "median_ms"]
#: Largest image or video frame detected (2**27, ~134 megapixels: a 108 MP phone photo
#: fits). Decoding and the pipeline hold ~9 bytes a pixel, ~1.2 GB here; a 1.5 MB PNG
#: of zeros may claim 40000 × 40000 pixels, so the header is read before decoding.
MAX_IMAGE_PIXELS = 2**27


def add_parser(sub) -> None:
    p = sub.add_parser("detect", help="lane detection on episode frames, images or videos",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", help="a scenario (highway3/dense, my.toml), an image or a video")
    p.add_argument("--out", type=Path,
                   help="scenario: output folder (default runs/detect); image or video: the "
                        "overlay file (default SOURCE_NAME.lanes.png / .mp4 here)")
    p.add_argument("--frames", type=positive_int,
                   help="decisions to score (scenario, default 100); at most this many video "
                        "frames (default all)")
    p.add_argument("--agent", default="sumo", help="who drives (scenario): sumo, keep_lane, ...")
    p.add_argument("--seed", type=seed_number, default=0,
                   help="episode and augment seed (episode k runs SUMO seed seed*1000+k)")
    p.add_argument("--augment", default="none",
                   help="scenario frames: none, worn, noise, light, shadows, occluded or all")
    p.add_argument("--tolerance-m", type=finite_float, default=0.5,
                   help="a detected point within this of the truth is correct (scenario)")
    p.add_argument("--overlay-every", type=positive_int, default=1,
                   help="write every K-th frame's overlay (scenario)")
    p.add_argument("--roi", help="image/video: region of interest x1,y1,x2,y2,x3,y3[,...] px")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    kind = source_kind(options.source)
    if kind == "scenario":
        return _main_scenario(options)
    return _main_camera(options, kind)


def source_kind(source: str) -> str:
    """'scenario', 'image' or 'video'; a LanesimError for a file that is none of them."""
    path = Path(source)
    suffix = path.suffix.lower()
    if path.is_dir():
        raise LanesimError(source, "is a folder", "give a scenario, an image or a video file")
    if not path.exists():
        if suffix in IMAGE_SUFFIXES | VIDEO_SUFFIXES:
            raise LanesimError(source, "no such file", "check the path")
        return "scenario"  # a bundled name like highway3/dense (load_scenario checks it)
    if suffix == ".toml":
        return "scenario"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    return "image"  # whatever else it is, reading it will tell


def _main_scenario(options: argparse.Namespace) -> int:
    from tqdm import tqdm

    from lanesim.agents.registry import parse_spec
    from lanesim.core.scenario import load_scenario
    from lanesim.experiments.frames import scenario_frames
    from lanesim.observe.augment import preset
    from lanesim.observe.lanes.score import summarise

    # Mistakes fail before anything is written or run.
    preset(options.augment)
    parse_spec(options.agent)
    load_scenario(options.source)
    if not options.tolerance_m > 0:
        raise LanesimError("--tolerance-m", f"{options.tolerance_m} is not positive",
                           "give a distance in metres, e.g. 0.5")
    frames = options.frames or 100
    out = check_output_folder(options.out or Path("runs/detect"))
    overlays = out / "overlays"
    rows, scores = [], []
    iterator = scenario_frames(options.source, frames, options.agent, options.seed,
                               options.augment, options.tolerance_m)
    for item in tqdm(iterator, total=frames, desc="frames", disable=options.quiet, unit="fr"):
        if item.index == 0:  # the env and the agent are up: only now is there output
            make_output_folder(overlays)
        monitor = item.monitor
        scores.append(monitor.score)
        rows.append({"frame": item.index, "episode": item.episode,
                     "time_s": round(item.time_s, 3), "road": item.road_id,
                     **monitor.score.row()})
        if item.index % options.overlay_every == 0:
            _write_image(overlays / f"frame_{item.index:05d}.png",
                         _draw_overlay(monitor, item.frame))
    summary = summarise(scores)
    _write_csv(out / "frames.csv", rows)
    head = {"scenario": options.source, "agent": options.agent, "seed": options.seed,
            "augment": options.augment, "tolerance_m": options.tolerance_m}
    _write_csv(out / "summary.csv", [{**head, **summary.row()}])
    print(format_table([summary.row()], SUMMARY_COLUMNS, floats="{:.3f}"))
    print(f"frames: {out / 'frames.csv'}\nsummary: {out / 'summary.csv'}\n"
          f"overlays: {overlays}/ (detected magenta, true green)")
    return 0


def _draw_overlay(monitor, frame: np.ndarray) -> np.ndarray:
    from lanesim.observe.lanes.overlay import draw_lanes

    return draw_lanes(frame, monitor.detection, monitor.frame_truth,
                      monitor.score.metric.accuracy, scale=2)


def _write_csv(path: Path, rows: list[dict]) -> None:
    with atomic_open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["frame"])
        writer.writeheader()
        writer.writerows(rows)


# -- ordinary images and videos -----------------------------------------------


def _main_camera(options: argparse.Namespace, kind: str) -> int:
    from lanesim.observe.lanes.camera import parse_roi

    source = Path(options.source)
    roi = parse_roi(options.roi) if options.roi else None
    default_suffix = ".lanes.png" if kind == "image" else ".lanes.mp4"
    out = options.out or Path(source.stem + default_suffix)
    if out.exists() and out.is_dir():
        raise LanesimError("--out", f"{out} is a folder", "give a file name for the overlay")
    if out.resolve() == source.resolve():
        raise LanesimError("--out", "would overwrite the input", "choose another file name")
    if not out.parent.exists():
        raise LanesimError("--out", f"no folder {out.parent}", "create it first")
    check_output_folder(out.parent)
    if kind == "image":
        return _detect_image(source, out, roi)
    return _detect_video(source, out, roi, options.frames, options.quiet)


def _read_image(path: Path) -> np.ndarray:
    import cv2

    size = _header_size(path)
    if size is not None:
        _check_pixels(path, *size)
    # libjpeg and libpng write their complaints ("Premature end of JPEG file") to fd 2.
    refusal = []
    with _native_stderr() as said:
        try:
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        except cv2.error as err:  # a format whose header we do not read: OpenCV's limit
            image, refusal = None, [err.err or "OpenCV refused it"]
    reason = "; ".join(dict.fromkeys(refusal + said))
    if image is None:
        raise LanesimError(path, "not an image OpenCV can read"
                           + (f": {reason}" if reason else ""),
                           f"give a PNG/JPEG image of at most {MAX_IMAGE_PIXELS} pixels, "
                           "a video, or a scenario")
    for line in said:  # a readable image's warnings are still the user's to see
        sys.stderr.write(line + "\n")
    return image[:, :, ::-1].copy()  # RGB


def _check_pixels(source: Path, width: int, height: int) -> None:
    if width * height > MAX_IMAGE_PIXELS:
        raise LanesimError(source, f"{width} × {height} pixels is too large to detect lanes in",
                           f"at most {MAX_IMAGE_PIXELS} pixels, about "
                           f"{MAX_IMAGE_PIXELS / 1e6:.0f} megapixels at ~9 bytes of memory "
                           "each; scale it down first")


def _header_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG file's header, without decoding its pixels;
    None for another format (OpenCV's own pixel limit then applies)."""
    try:
        with path.open("rb") as f:
            head = f.read(24)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
                return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
            if head[:2] == b"\xff\xd8":
                f.seek(2)
                return _jpeg_frame_size(f)
    except OSError:
        return None  # unreadable: imread says so
    return None


#: JPEG start-of-frame markers (C4, C8 and CC are other segments); they hold the size.
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _jpeg_frame_size(f) -> tuple[int, int] | None:
    """Walk a JPEG's segments up to its start of frame: (width, height), or None."""
    while True:
        if f.read(1) != b"\xff":
            return None  # not at a marker (or the end): OpenCV will say what is wrong
        marker = f.read(1)
        while marker == b"\xff":  # fill bytes before a marker
            marker = f.read(1)
        if not marker or marker[0] == 0xDA:  # the end, or the image data before any frame
            return None
        if 0xD0 <= marker[0] <= 0xD8 or marker[0] == 0x01:  # markers without a length
            continue
        length = int.from_bytes(f.read(2), "big")
        if marker[0] in _JPEG_SOF:
            sof = f.read(5)
            if len(sof) < 5:
                return None
            return int.from_bytes(sof[3:5], "big"), int.from_bytes(sof[1:3], "big")
        if length < 2:
            return None
        f.seek(length - 2, 1)


def _detect_image(source: Path, out: Path, roi) -> int:
    from lanesim.observe.lanes.camera import detect_camera_lanes, draw_camera_lanes

    image = _read_image(source)
    _check_roi(roi, image.shape)
    lanes = detect_camera_lanes(image, roi)
    picture = draw_camera_lanes(image, lanes)
    _write_image(out, picture)
    lines_csv = out.with_suffix(".csv")
    _write_csv(lines_csv, [_line_row(0, "left", lanes.left), _line_row(0, "right", lanes.right)])
    for side, line in (("left", lanes.left), ("right", lanes.right)):
        print(f"{side:5s}: " + ("not found" if line is None else
                                f"({line.x_bottom:.1f}, {line.y_bottom:.1f}) → "
                                f"({line.x_top:.1f}, {line.y_top:.1f}) from "
                                f"{line.segments} segments"))
    print(f"overlay: {out}\nlines: {lines_csv}")
    return 0


def _write_image(path: Path, picture_rgb: np.ndarray) -> None:
    import cv2

    try:
        with atomic_path(path) as tmp:
            try:
                ok = cv2.imwrite(str(tmp), picture_rgb[:, :, ::-1])
            except cv2.error:
                ok = False
            if not ok:
                raise LanesimError("--out", f"cannot write an image to {path}",
                                   "use a .png or .jpg file name")
    except OSError as err:
        raise LanesimError("--out", f"cannot write {path}: {err.strerror}",
                           "choose a folder you can write to") from None


def _detect_video(source: Path, out: Path, roi, max_frames: int | None, quiet: bool) -> int:
    import cv2
    from tqdm import tqdm

    from lanesim.observe.lanes.camera import detect_camera_lanes, draw_camera_lanes

    with _native_stderr() as said:
        capture = cv2.VideoCapture(str(source))
        # The stream's frame size is known before a frame is decoded.
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if size[0] * size[1] > MAX_IMAGE_PIXELS:
            capture.release()
            _check_pixels(source, *size)
        ok, first = capture.read() if capture.isOpened() else (False, None)
    if not ok:
        capture.release()
        # ffmpeg's own reason ("moov atom not found") goes into our one line.
        reason = "; ".join(dict.fromkeys(_FFMPEG_PREFIX.sub("", line) for line in said))
        raise LanesimError(source, "not a video OpenCV can read"
                           + (f": ffmpeg says {reason}" if reason else ""),
                           "give an MP4/AVI video, an image, or a scenario")
    for line in said:  # a readable video's warnings are still the user's to see
        sys.stderr.write(line + "\n")
    fps = capture.get(cv2.CAP_PROP_FPS) or 25.0
    total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) or None
    if max_frames:
        total = min(total, max_frames) if total else max_frames
    height, width = first.shape[:2]
    _check_roi(roi, first.shape)
    fourcc = cv2.VideoWriter_fourcc(*("MJPG" if out.suffix.lower() == ".avi" else "mp4v"))
    with atomic_path(out) as tmp:
        writer = cv2.VideoWriter(str(tmp), fourcc, fps, (width, height))
        if not writer.isOpened():
            capture.release()
            raise LanesimError("--out", f"cannot write a video to {out}",
                               "use a .mp4 or .avi file name")
        rows, frame, index = [], first, 0
        held = {"left": None, "right": None}
        bar = tqdm(total=total, desc="video frames", disable=quiet, unit="fr")
        try:
            while frame is not None and (max_frames is None or index < max_frames):
                rgb = frame[:, :, ::-1]
                lanes = detect_camera_lanes(rgb, roi)
                # A side missing in one frame keeps the last line seen (marked in the CSV).
                sides = {}
                for side in ("left", "right"):
                    line = getattr(lanes, side)
                    sides[side] = (line, False) if line is not None else (held[side], True)
                    if line is not None:
                        held[side] = line
                shown = replace(lanes, left=sides["left"][0], right=sides["right"][0])
                writer.write(draw_camera_lanes(rgb, shown)[:, :, ::-1].copy())
                rows += [_line_row(index, side, line, kept) for side, (line, kept) in sides.items()]
                index += 1
                bar.update()
                ok, frame = capture.read()
                frame = frame if ok else None
        finally:
            bar.close()
            capture.release()
            writer.release()
    lines_csv = out.with_suffix(".csv")
    _write_csv(lines_csv, rows)
    found = sum(1 for r in rows if r["found"] == 1)
    print(f"{index} frames, {found} of {2 * index} lines found in their own frame\n"
          f"overlay: {out}\nlines: {lines_csv}")
    return 0


_FFMPEG_PREFIX = re.compile(r"^\[[^\]]*@ 0x[0-9a-f]+\]\s*")


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Collect what C libraries (ffmpeg inside OpenCV) write to fd 2 in the block."""
    sys.stderr.flush()
    saved = os.dup(2)
    said: list[str] = []
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            said += [line.strip() for line in sink.read().decode(errors="replace").splitlines()
                     if line.strip()]


def _line_row(index: int, side: str, line, held: bool = False) -> dict:
    row = {"frame": index, "side": side, "found": int(line is not None and not held),
           "x_bottom": "", "y_bottom": "", "x_top": "", "y_top": "", "segments": ""}
    if line is not None:
        row.update({"x_bottom": round(line.x_bottom, 2), "y_bottom": round(line.y_bottom, 2),
                    "x_top": round(line.x_top, 2), "y_top": round(line.y_top, 2),
                    "segments": 0 if held else line.segments})
    return row


def _check_roi(roi, shape: tuple[int, ...]) -> None:
    if roi is None:
        return
    height, width = shape[:2]
    inside = (roi[:, 0] >= -1) & (roi[:, 0] <= width) & (roi[:, 1] >= -1) & (roi[:, 1] <= height)
    if not inside.all():
        raise LanesimError("--roi", f"a vertex lies outside the {width}×{height} image",
                           "give pixel coordinates inside the image")
