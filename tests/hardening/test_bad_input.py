"""Bad input from an adversarial user: one line, exit status 2, nothing half-written.

Non-finite numbers in TOML, output folders that cannot exist, seed lists past the
cap, failures that used to print several lines (a factory that is not one, a
broken video, a message with newlines), a pipe closed early, and ``--gui``
without a display. Everything runs the real CLI.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lanesim.core.errors import SumoError
from tests.experiments.batch.batch_helpers import write_spec
from tests.refusals import refused

SCENARIO = """[network]
name = "highway3"
[traffic]
density_veh_h_lane = {density}
warmup_s = 5
[ego]
max_speed_mps = {max_speed}
start_lane = {start_lane}
[episode]
duration_s = 5
"""


def scenario(folder: Path, density="300", max_speed="30.0", start_lane="0") -> Path:
    path = folder / "scenario.toml"
    path.write_text(SCENARIO.format(density=density, max_speed=max_speed,
                                    start_lane=start_lane))
    return path


# -- nan and inf are bad values wherever a float is read -------------------------


@pytest.mark.parametrize(("key", "changes"), [
    ("traffic.density_veh_h_lane", {"density": "nan"}),
    ("ego.max_speed_mps", {"max_speed": "inf"}),
    ("ego.max_speed_mps", {"max_speed": "-inf"}),
])
def test_non_finite_scenario_values_are_refused(tmp_path, run_cli, key, changes):
    path = scenario(tmp_path, **changes)
    out = tmp_path / "out"
    refused(run_cli("run", path, "--out", out), str(path), key, "finite number")
    assert not out.exists()


def test_non_finite_spec_override_is_refused(tmp_path, run_cli):
    spec = write_spec(tmp_path / "nan.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=[0], overrides={"traffic": {"density_veh_h_lane": float("nan")}})
    out = tmp_path / "out"
    refused(run_cli("batch", spec, "--out", out), "density_veh_h_lane", "finite number")
    assert not out.exists()


def test_non_finite_command_line_float_is_refused(tmp_path, run_cli):
    refused(run_cli("detect", "highway3/light", "--tolerance-m", "nan", "--out", tmp_path / "d"),
            "--tolerance-m", "not a finite number")
    refused(run_cli("net", "new", "highway", "--length-m", "inf", "--out", tmp_path / "n"),
            "--length-m", "not a finite number")
    assert not (tmp_path / "d").exists() and not (tmp_path / "n").exists()


# -- an --out that cannot be a folder, in every command ----------------------------


def _bad_outs(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "a_file"
    a_file.write_text("mine\n")
    return {"proc": Path("/proc/lanesim-x"), "under_a_file": a_file / "sub", "a_file": a_file}


COMMANDS = {
    "run": lambda spec, out: ["run", "highway3/light", "--out", out],
    "batch": lambda spec, out: ["batch", spec, "--out", out],
    "train": lambda spec, out: ["train", "highway3/light", "--steps", "10", "--out", out],
    "detect": lambda spec, out: ["detect", "highway3/light", "--frames", "1", "--out", out],
    "net new": lambda spec, out: ["net", "new", "highway", "--length-m", "300", "--out", out],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_unusable_out_is_one_line_in_every_command(tmp_path, run_cli, command):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=[0])
    for kind, out in _bad_outs(tmp_path).items():
        line = refused(run_cli(*COMMANDS[command](spec, out)))
        assert str(out) in line or "--out" in line, (kind, line)
        assert (tmp_path / "a_file").read_text() == "mine\n"  # never touched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "spec.toml"]


# -- a mistake found late leaves no output behind ----------------------------------


@pytest.mark.sumo
def test_run_with_a_bad_start_lane_leaves_no_folder(tmp_path, run_cli):
    out = tmp_path / "out"
    refused(run_cli("--quiet", "run", scenario(tmp_path, start_lane="5"), "--out", out),
            "ego.start_lane = 5")
    assert not out.exists()


def test_detect_with_a_bad_agent_leaves_no_overlays(tmp_path, run_cli):
    out = tmp_path / "out"
    refused(run_cli("--quiet", "detect", scenario(tmp_path), "--frames", "2", "--agent",
                    f"dqn:{tmp_path / 'missing.pt'}", "--out", out), "no such checkpoint")
    assert not out.exists()


def test_net_new_refuses_absurd_sizes(tmp_path, run_cli):
    out = tmp_path / "road"
    refused(run_cli("net", "new", "highway", "--length-m", "1e9", "--out", out),
            "length_m", "<= 100000")
    refused(run_cli("net", "new", "highway", "--lanes", "80", "--out", out), "lanes = 80")
    refused(run_cli("net", "new", "highway", "--curve-radius-m", "1e12", "--out", out),
            "curve_radii_m[0]")
    assert list(tmp_path.iterdir()) == []  # no scratch folder either


# -- --seeds has the cap of { start, count } ---------------------------------------


@pytest.mark.parametrize(("seeds", "fragment"), [
    ("0-1999999", "more than 100000 seeds"),
    ("1999990-2000010", "seeds go up to 2000000"),
    ("0-99999,200000-200001", "more than 100000 seeds"),
])
def test_seed_ranges_respect_the_cap(tmp_path, run_cli, seeds, fragment):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=[0])
    refused(run_cli("batch", spec, "--seeds", seeds, "--out", tmp_path / "out"), fragment)
    assert not (tmp_path / "out").exists()


def test_a_listed_seed_list_respects_the_cap(tmp_path, run_cli):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=list(range(100_001)))
    refused(run_cli("batch", spec, "--out", tmp_path / "out"), "100001 seeds")


# -- what used to take several lines takes one -------------------------------------


def test_a_callable_that_is_not_a_policy_factory(tmp_path, run_cli):
    out = tmp_path / "out"
    refused(run_cli("run", "highway3/light", "--agent", "python:json:loads", "--out", out),
            "python:json:loads", "the factory failed: TypeError")
    assert not out.exists()


def test_a_broken_video_is_one_line_with_ffmpegs_reason(tmp_path):
    video = tmp_path / "broken.mp4"
    video.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(2000))
    # A subprocess: ffmpeg writes to file descriptor 2 itself, past pytest's capture.
    done = subprocess.run([sys.executable, "-m", "lanesim", "detect", str(video), "--out",
                           str(tmp_path / "o.mp4")], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lanesim: error: "), lines
    assert "moov atom not found" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.mp4"]


def test_a_sumo_message_with_newlines_is_one_line():
    err = SumoError("net.xml", "Error: Unknown from-edge 'zz'\nError: Quitting (on error).",
                    "fix the network\nthen retry")
    assert "\n" not in err.line()
    assert err.line() == ("net.xml: Error: Unknown from-edge 'zz' Error: Quitting (on error). "
                          "(fix the network then retry)")


@pytest.mark.sumo
def test_batch_into_a_closed_pipe_exits_quietly(tmp_path):
    spec = write_spec(tmp_path / "spec.toml", scenarios=["highway3/light"], agents=["sumo"],
                      seeds=[0])
    # Unbuffered, so the first line reaches head (which then leaves) long before the rest.
    command = (f"{sys.executable} -u -m lanesim --quiet batch {spec} --workers 1 --out "
               f"{tmp_path / 'out'} | head -1")
    done = subprocess.run(["bash", "-o", "pipefail", "-c", command], capture_output=True,
                          text=True, timeout=120)
    assert done.stdout.startswith("batch: 1 episodes"), done
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr
    assert done.returncode == 1  # lanesim's status through pipefail: not a crash (-13, 120)


# -- --gui without a display --------------------------------------------------------


@pytest.mark.parametrize(("display", "fragment"), [
    (None, "no display here"),
    (":97", "does not answer"),
])
def test_gui_without_a_display_is_one_line_at_once(tmp_path, run_cli, monkeypatch, display,
                                                   fragment):
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
    else:
        monkeypatch.setenv("DISPLAY", display)
    refused(run_cli("run", "highway3/light", "--gui", "--out", tmp_path / "out"), "--gui",
            fragment)
    assert not (tmp_path / "out").exists()


def test_train_checks_fit_before_writing(tmp_path, run_cli):
    from lanesim.agents.dqn.checkpoint import BUNDLED_CHECKPOINT

    out = tmp_path / "train"
    # The bundled model reads the sensor; an image-only run cannot start from it.
    refused(run_cli("train", "highway3/light", "--obs", "image", "--steps", "10",
                    "--init-from", BUNDLED_CHECKPOINT, "--out", out), "--init-from")
    refused(run_cli("train", scenario(tmp_path, density="nan"), "--steps", "10", "--out", out),
            "finite number")
    assert not out.exists()


def test_net_new_removes_its_scratch_folder_when_terminated(tmp_path):
    import signal
    import time

    out = tmp_path / "road"
    curves = [arg for _ in range(50) for arg in ("--curve-radius-m", "5000")]
    proc = subprocess.Popen([sys.executable, "-m", "lanesim", "net", "new", "highway",
                             "--length-m", "100000", "--lanes", "8", *curves, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".lanesim-new-*")):  # the build has begun
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["lanesim: interrupted"]
    assert list(tmp_path.iterdir()) == []  # neither the scratch folder nor a half road
