"""The classic pipeline on forward-camera pictures: a drawn perspective road with known lines."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest

from lanesim.cli import main
from lanesim.core.errors import LanesimError
from lanesim.observe.lanes.camera import default_roi, detect_camera_lanes, parse_roi

W, H = 640, 360
VANISHING = (322.0, 178.0)
LEFT_BOTTOM, RIGHT_BOTTOM = 148.0, 497.0


def x_on(bottom_x: float, y: float) -> float:
    """Column of the line from (bottom_x, H - 1) to the vanishing point, at row y."""
    return bottom_x + (VANISHING[0] - bottom_x) * (H - 1 - y) / (H - 1 - VANISHING[1])


def perspective_road(seed: int = 0, shift: float = 0.0) -> np.ndarray:
    """Gray road converging to a vanishing point, two white lane lines, sensor noise."""
    image = np.full((H, W, 3), 40, np.uint8)
    y_far = 188.0
    road = np.array([[x_on(-250, H - 1), H - 1], [x_on(-250, y_far), y_far],
                     [x_on(W + 250, y_far), y_far], [x_on(W + 250, H - 1), H - 1]])
    cv2.fillPoly(image, [np.rint(road * 16).astype(np.int32)], (100, 100, 104), cv2.LINE_AA, 4)
    for bottom in (LEFT_BOTTOM + shift, RIGHT_BOTTOM + shift):
        a = np.array([bottom, H - 1.0])
        b = np.array([x_on(bottom, 196.0), 196.0])
        cv2.line(image, tuple(np.rint(a * 16).astype(int)), tuple(np.rint(b * 16).astype(int)),
                 (235, 235, 235), 5, cv2.LINE_AA, 4)
    noise = np.random.default_rng(seed).normal(0, 8, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def read_lines(path) -> dict[str, dict[str, str]]:
    with open(path, newline="") as f:
        return {row["side"]: row for row in csv.DictReader(f)}


def test_detect_on_an_image_recovers_the_drawn_lines(tmp_path, capsys):
    source = tmp_path / "road.png"
    cv2.imwrite(str(source), perspective_road()[:, :, ::-1])
    out = tmp_path / "road_lanes.png"
    assert main(["detect", str(source), "--out", str(out)]) == 0
    assert "left" in capsys.readouterr().out
    overlay = cv2.imread(str(out))
    assert overlay.shape == (H, W, 3)
    lines = read_lines(out.with_suffix(".csv"))
    for side, bottom in (("left", LEFT_BOTTOM), ("right", RIGHT_BOTTOM)):
        row = lines[side]
        assert row["found"] == "1"
        y_bottom, y_top = float(row["y_bottom"]), float(row["y_top"])
        assert y_bottom == H - 1 and y_top < 240  # extrapolated up to near the ROI's apex
        assert float(row["x_bottom"]) == pytest.approx(x_on(bottom, y_bottom), abs=3.0)
        assert float(row["x_top"]) == pytest.approx(x_on(bottom, y_top), abs=3.0)
    # The overlay is red along the left line (RGB red = BGR (0, 0, 255)).
    y = 300
    x = round(x_on(LEFT_BOTTOM, y))
    b, g, r = overlay[y, x - 2:x + 3].astype(int).max(axis=0)
    assert r > 200 and r - g > 40


def test_region_of_interest_default_and_custom():
    roi = default_roi(W, H)
    assert roi[1] == pytest.approx([0.5 * (W - 1), 0.58 * (H - 1)])
    image = perspective_road()
    lanes = detect_camera_lanes(image)
    assert lanes.left is not None and lanes.right is not None
    # A triangle over the left half only sees the left line.
    only_left = detect_camera_lanes(image, parse_roi("0,359,322,178,322,359"))
    assert only_left.left is not None and only_left.right is None
    with pytest.raises(LanesimError, match="--roi"):
        parse_roi("1,2,a,4,5,6")
    with pytest.raises(LanesimError, match="three x,y pairs"):
        parse_roi("1,2,3,4")


def test_detect_on_a_video_writes_an_overlay_video_and_lines(tmp_path):
    source = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(source), cv2.VideoWriter_fourcc(*"MJPG"), 10, (W, H))
    for k in range(6):
        writer.write(perspective_road(seed=k, shift=2.0 * k)[:, :, ::-1])
    writer.release()
    out = tmp_path / "clip_lanes.mp4"
    assert main(["--quiet", "detect", str(source), "--out", str(out)]) == 0
    capture = cv2.VideoCapture(str(out))
    frames = 0
    while capture.read()[0]:
        frames += 1
    assert frames == 6
    with open(out.with_suffix(".csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 and all(r["found"] == "1" for r in rows)
    left = [r for r in rows if r["side"] == "left"]
    assert float(left[5]["x_bottom"]) - float(left[0]["x_bottom"]) == pytest.approx(10, abs=3)


def test_unreadable_inputs_end_in_one_line(tmp_path, capsys):
    text = tmp_path / "notes.png"
    text.write_text("not a picture")
    assert main(["detect", str(text), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lanesim: error: ") and err.count("\n") == 1
    assert "not an image OpenCV can read" in err
    bad_video = tmp_path / "clip.mp4"
    bad_video.write_bytes(b"\x00" * 100)
    assert main(["detect", str(bad_video)]) == 2
    assert "not a video OpenCV can read" in capsys.readouterr().err
    assert main(["detect", str(tmp_path / "missing.jpg")]) == 2
    assert "no such file" in capsys.readouterr().err
    good = tmp_path / "road.png"
    cv2.imwrite(str(good), perspective_road()[:, :, ::-1])
    assert main(["detect", str(good), "--roi", "0,0,9999,0,0,100"]) == 2
    assert "outside" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
