"""Inputs that multiply memory are refused before the memory is asked for.

An occupancy grid of a billion cells, a 1.5 MB PNG that claims 40000 × 40000
pixels, a JPEG header claiming 60000 × 60000, a seed past SUMO's 32-bit range,
TOML nested 100,000 levels deep: each is one line naming the file (or flag) and
the limit, exit status 2, nothing written. The real CLI reads real files.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanesim.cli import detect
from lanesim.core import config
from lanesim.core.scenario import MAX_GRID_OBSERVATION_BYTES
from lanesim.core.seeds import MAX_EPISODES_PER_SEED, episode_seed
from lanesim.experiments.batch.spec import MAX_SEED
from tests.refusals import refused

# -- occupancy grid cells -------------------------------------------------------


def grid_scenario(folder: Path, grid: str) -> Path:
    path = folder / "grid.toml"
    path.write_text(f'[network]\nname = "highway3"\n[observation]\noccupancy_grid = true\n{grid}\n')
    return path


@pytest.mark.parametrize(("grid", "shown"), [
    ("grid_step_m = [0.001, 0.001]", "55000 × 55000 cells"),
    ("grid_size_m = [-1e7, 1e7, -1e7, 1e7]", "4000000 × 4000000 cells"),
])
def test_a_grid_of_too_many_cells_is_refused_at_load(tmp_path, run_cli, grid, shown):
    path = grid_scenario(tmp_path, grid)
    refused(run_cli("scenario", "show", path), str(path), "observation.grid_size_m",
            "grid_step_m", shown, "at most 1 MiB", "at most 65536 cells")


def test_the_grid_cap_is_one_mebibyte_of_float32_layers(tmp_path, run_cli):
    # 256 × 256 cells × 4 layers × 4 bytes is exactly the cap; one more column is not.
    assert 256 * 256 * 4 * 4 == MAX_GRID_OBSERVATION_BYTES
    step = 55 / 256
    fits = grid_scenario(tmp_path, f"grid_step_m = [{step!r}, {step!r}]")
    assert run_cli("scenario", "show", fits).status == 0
    wider = grid_scenario(tmp_path, f"grid_size_m = [-27.5, {27.5 + step!r}, -27.5, 27.5]\n"
                                    f"grid_step_m = [{step!r}, {step!r}]")
    refused(run_cli("scenario", "show", wider), "257 × 256 cells")
    # Fewer layers may have more cells: the cap is the observation's bytes.
    one_layer = grid_scenario(tmp_path, f"grid_size_m = [-27.5, {27.5 + step!r}, -27.5, 27.5]\n"
                                        f"grid_step_m = [{step!r}, {step!r}]\n"
                                        'grid_features = ["presence"]')
    assert run_cli("scenario", "show", one_layer).status == 0


def test_a_huge_grid_is_fine_while_the_grid_is_off(tmp_path, run_cli):
    path = tmp_path / "off.toml"
    path.write_text('[network]\nname = "highway3"\n[observation]\ngrid_step_m = [0.001, 0.001]\n')
    assert run_cli("scenario", "show", path).status == 0


# -- image pixels, read from the header before decoding ---------------------------


def zeros_png(path: Path, width: int, height: int) -> None:
    """A valid grayscale PNG of zeros, written without holding its pixels.

    The pixel data (a filter byte and ``width`` zeros per row) is one block of rows,
    deflated once with a full flush (which resets the compressor, so the block's
    bytes decode on their own) and repeated; the Adler-32 of n zeros is n·2¹⁶ + 1.
    """
    rows = next(r for r in range(min(height, 200), 0, -1) if height % r == 0)
    block = bytes((width + 1) * rows)
    raw = zlib.compressobj(9, zlib.DEFLATED, -15)
    piece = raw.compress(block) + raw.flush(zlib.Z_FULL_FLUSH)
    last = zlib.compressobj(9, zlib.DEFLATED, -15).flush()  # an empty final block
    total = (width + 1) * height
    idat = (b"\x78\xda" + piece * (height // rows) + last
            + struct.pack(">I", ((total % 65521) << 16) | 1))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    path.write_bytes(b"\x89PNG\r\n\x1a\n"
                     + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", idat) + chunk(b"IEND", b""))


def test_the_streamed_png_is_a_real_png(tmp_path):
    path = tmp_path / "small.png"
    zeros_png(path, 301, 400)
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert image.shape == (400, 301) and not image.any()


@pytest.mark.parametrize("side", [40000, 20000])
def test_a_huge_png_is_refused_before_decoding(tmp_path, run_cli, side):
    path = tmp_path / f"zeros{side}.png"
    zeros_png(path, side, side)
    assert path.stat().st_size < 2_000_000  # ~1.5 MB claiming 1.6 gigapixels
    out = tmp_path / "out.png"
    refused(run_cli("detect", path, "--out", out), str(path),
            f"{side} × {side} pixels is too large", f"at most {detect.MAX_IMAGE_PIXELS} pixels")
    assert not out.exists() and not out.with_suffix(".csv").exists()


def test_a_jpeg_claiming_huge_dimensions_is_refused(tmp_path, run_cli):
    ok, encoded = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(encoded.tobytes())
    sof = data.index(b"\xff\xc0")  # baseline start of frame: FF C0, length, precision, H, W
    data[sof + 5:sof + 9] = struct.pack(">HH", 60000, 60000)
    path = tmp_path / "claims.jpg"
    path.write_bytes(bytes(data))
    refused(run_cli("detect", path, "--out", tmp_path / "out.png"), str(path),
            "60000 × 60000 pixels is too large")


def test_the_pixel_cap_reads_the_header_of_an_ordinary_image(tmp_path, run_cli, monkeypatch):
    # Real PNG and JPEG files a little over a lowered cap; just under it they are detected.
    for suffix in (".png", ".jpg"):
        path = tmp_path / f"road{suffix}"
        cv2.imwrite(str(path), np.full((60, 80, 3), 90, np.uint8))
        assert detect._header_size(path) == (80, 60)
        monkeypatch.setattr(detect, "MAX_IMAGE_PIXELS", 80 * 60 - 1)
        refused(run_cli("detect", path, "--out", tmp_path / "o.png"), "80 × 60 pixels")
        monkeypatch.setattr(detect, "MAX_IMAGE_PIXELS", 80 * 60)
        assert run_cli("detect", path, "--out", tmp_path / "o.png").status == 0


# -- seeds --------------------------------------------------------------------


def test_detect_caps_its_seed_like_batch(tmp_path, run_cli):
    out = tmp_path / "out"
    refused(run_cli("detect", "highway3/dense", "--seed", str(MAX_SEED + 1), "--out", out),
            "--seed", f"seeds go up to {MAX_SEED}")
    refused(run_cli("detect", "highway3/dense", "--seed", "9999999999", "--out", out),
            "seeds go up to")
    assert not out.exists()
    # Every capped seed's episodes stay inside SUMO's 32-bit seed.
    assert episode_seed(MAX_SEED, MAX_EPISODES_PER_SEED - 1) < 2**31 - 1


# -- TOML that defeats the parser --------------------------------------------------


def test_deeply_nested_toml_is_one_line(tmp_path, run_cli):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 100_000 + "\n")
    refused(run_cli("scenario", "show", path), str(path), "nested too deeply")
    spec = tmp_path / "deep_spec.toml"
    spec.write_text("[network]\nx = " + "{ a = " * 50_000 + "\n")
    refused(run_cli("batch", spec, "--out", tmp_path / "out"), str(spec), "nested too deeply")
    assert not (tmp_path / "out").exists()


def test_a_toml_file_too_big_to_be_a_config_is_not_read(tmp_path, run_cli):
    path = tmp_path / "huge.toml"
    with path.open("wb") as f:  # sparse: no disk used, and never read
        f.truncate(config.MAX_TOML_BYTES + 1)
    refused(run_cli("scenario", "show", path), str(path), "too big for a TOML config", "16 MiB")


def test_a_video_whose_frames_exceed_the_cap_is_refused_before_reading(tmp_path, run_cli,
                                                                       monkeypatch):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (80, 60))
    for _ in range(3):
        writer.write(np.full((60, 80, 3), 90, np.uint8))
    writer.release()
    out = tmp_path / "out.mp4"
    monkeypatch.setattr(detect, "MAX_IMAGE_PIXELS", 80 * 60 - 1)
    refused(run_cli("detect", path, "--out", out), str(path), "80 × 60 pixels is too large")
    assert not out.exists()
    monkeypatch.setattr(detect, "MAX_IMAGE_PIXELS", 80 * 60)
    assert run_cli("detect", path, "--out", out).status == 0 and out.is_file()


def test_a_truncated_jpeg_is_one_line_with_libjpegs_reason(tmp_path):
    path = tmp_path / "cut.jpg"
    path.write_bytes(b"\xff\xd8\xff\xe0\x00")
    # A subprocess: libjpeg writes "Premature end of JPEG file" to descriptor 2 itself.
    done = subprocess.run([sys.executable, "-m", "lanesim", "detect", str(path), "--out",
                           str(tmp_path / "o.png")], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lanesim: error: "), lines
    assert "not an image OpenCV can read: Premature end of JPEG file" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.jpg"]
