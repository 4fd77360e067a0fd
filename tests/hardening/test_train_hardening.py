"""``lanesim train`` and DQN checkpoints tried as an adversarial user would.

More env processes or replay memory than the machine holds, Ctrl-C and SIGTERM in a
real ``lanesim train`` process, a resume with a smaller budget, a disk that fills up
(a real tmpfs of a few MB), the progress bar and the learning curve after a resume,
and checkpoints that load safely but do not fit together. Everything runs the real
CLI or the real training loop; checkpoints that need no training are made by the
real writer (``save_checkpoint``) from an untrained learner, without SUMO.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from lanesim.agents.dqn.checkpoint import (
    CHECKPOINT_NAME,
    load_checkpoint,
    save_checkpoint,
    space_signature,
)
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.envs import scenario_overrides
from lanesim.agents.dqn.learner import Learner
from lanesim.agents.dqn.limits import (
    REPLAY_SHARE,
    WORKERS_PER_CORE,
    available_memory,
    usable_cores,
)
from lanesim.agents.dqn.replay import ReplayMemory
from lanesim.agents.dqn.train import train
from lanesim.agents.dqn.training import TrainingLog, WriteFailed, writing
from lanesim.core.errors import LanesimError
from lanesim.env import LanesimEnv
from tests.experiments.batch.batch_helpers import write_spec
from tests.procs import children, group_alive
from tests.refusals import refused
from tests.roads import short_highway3_scenario

#: Flags of a run that takes seconds: sensor input, a small memory and batches.
SMALL = ["--obs", "sensor", "--learning-starts", "60", "--buffer-size", "1000",
         "--batch-size", "8", "--test-episodes", "0"]


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory) -> str:
    return short_highway3_scenario(tmp_path_factory.mktemp("scen"), 800, 20, 15)


def small_config(scenario: str, steps: int, **changes) -> DQNConfig:
    return DQNConfig(scenario=scenario, obs="sensor", total_steps=steps, learning_starts=60,
                     buffer_size=1_000, batch_size=8, target_update_steps=50,
                     checkpoint_every=100, test_episodes=0, seed=3, **changes)


def untrained_checkpoint(path: Path, scenario: str, **changes) -> Path:
    """A real checkpoint of an untrained network for ``scenario`` (SUMO does not start)."""
    cfg = small_config(scenario, 100, **changes)
    env = LanesimEnv(scenario, overrides=scenario_overrides(cfg))
    try:
        signature = space_signature(env.observation_space)
    finally:
        env.close()
    return save_checkpoint(path, Learner(cfg, signature, 5), cfg, signature, 0, 0, 1.0,
                           np.random.default_rng(0), 5)


def lanesim(*args) -> list[str]:
    return [sys.executable, "-m", "lanesim", "--quiet", *map(str, args)]


def data_rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# -- 1. env processes: bounded by the machine ---------------------------------------


def test_more_env_workers_than_the_machine_runs_are_refused_before_any_starts(
        tmp_path, run_cli, tiny_scenario):
    limit = WORKERS_PER_CORE * usable_cores()
    before = set(children(os.getpid()))
    out = tmp_path / "run"
    line = refused(run_cli("train", tiny_scenario, *SMALL, "--num-envs", "1000", "--out", out),
                   "--num-envs: 1000 env worker processes", f"at most {limit}",
                   f"{WORKERS_PER_CORE} per CPU core", f"use --num-envs {limit} or fewer")
    assert "MiB" in line  # the reason: what each worker takes
    assert set(children(os.getpid())) == before and not out.exists()
    # One past the bound is refused too; the bound itself is allowed by this check.
    refused(run_cli("train", tiny_scenario, *SMALL, "--num-envs", str(limit + 1), "--out", out),
            f"{limit + 1} env worker processes")


def test_more_egos_than_one_sumo_hosts_are_refused(tmp_path, run_cli, tiny_scenario):
    out = tmp_path / "run"
    refused(run_cli("train", tiny_scenario, *SMALL, "--vector-env", "egos", "--num-envs", "100",
                    "--out", out), "--num-envs: 100 egos in one SUMO", "at most 64")
    assert not out.exists()


def test_more_ray_actors_than_the_machine_runs_are_refused(tmp_path, run_cli, tiny_scenario):
    pytest.importorskip("ray")
    out = tmp_path / "run"
    limit = WORKERS_PER_CORE * usable_cores()
    refused(run_cli("train", tiny_scenario, *SMALL, "--backend", "ray", "--actors", "500",
                    "--out", out), "--actors: 500 Ray actor processes", f"at most {limit}")
    assert not out.exists()


# -- 2. the replay memory: its bytes against the memory available --------------------


def test_a_replay_memory_past_the_memory_available_is_refused(tmp_path, run_cli,
                                                              tiny_scenario):
    out = tmp_path / "run"
    line = refused(run_cli("train", tiny_scenario, *SMALL[:4], "--batch-size", "8",
                           "--buffer-size", "100000000000", "--out", out),
                   "--buffer-size: a replay memory of 100000000000 transitions needs",
                   "TiB (400 bytes each)", "available")
    assert not out.exists()
    # The capacity the hint offers is about the share of memory the check allows (the
    # memory available moves a little between the check and this line).
    offered = int(line.split("use --buffer-size ")[1].split()[0])
    signature = {"sensor": [[4, 360], "float32"], "ego": [[6], "float32"]}
    share = ReplayMemory.bytes_needed(offered, signature) / (REPLAY_SHARE * available_memory())
    assert 0.5 < share < 1.5, share


@pytest.mark.parametrize("signature", [
    {"sensor": [[4, 360], "float32"], "ego": [[6], "float32"]},
    {"image": [[4, 80, 80], "uint8"], "sensor": [[2, 90], "float32"], "ego": [[6], "float32"]},
    {"kinematics": [[15, 7], "float32"], "ego": [[6], "float32"]},
], ids=["sensor", "image and sensor", "kinematics"])
def test_the_bytes_checked_are_the_bytes_allocated(signature):
    memory = ReplayMemory(1_001, signature, streams=3)
    arrays = [*memory.frames.values(), memory.first, memory.has_transition, memory.action,
              memory.reward, memory.terminated, memory.written]
    arrays += [a for a in (memory.ego, memory.kinematics) if a is not None]
    assert ReplayMemory.bytes_needed(1_001, signature, streams=3) == sum(a.nbytes
                                                                          for a in arrays)


# -- 3. Ctrl-C and SIGTERM: a checkpoint, the curve, and how to go on ----------------




@pytest.mark.sumo
@pytest.mark.slow
@pytest.mark.parametrize(("signum", "num_envs", "to_group"), [
    (signal.SIGINT, 2, True),    # Ctrl-C: the terminal signals the whole group, workers too
    (signal.SIGTERM, 1, False),  # kill PID
], ids=["ctrl-c with 2 env workers", "sigterm"])
def test_a_signal_saves_the_run_and_says_how_to_resume(tmp_path, tiny_scenario, signum,
                                                       num_envs, to_group):
    out = tmp_path / "run"
    proc = subprocess.Popen(lanesim("train", tiny_scenario, *SMALL, "--steps", "100000",
                                    "--checkpoint-every", "100000", "--num-envs", num_envs,
                                    "--out", out),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        # Trained some steps: past the observing phase, episodes logged, no checkpoint yet.
        while not ((out / "training.csv").exists()
                   and any(r["phase"] == "train" for r in data_rows(out / "training.csv"))):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "training never got going"
            time.sleep(0.2)
        assert not (out / CHECKPOINT_NAME).exists()
        logged = max(int(r["step"]) for r in data_rows(out / "training.csv"))
        (os.killpg if to_group else os.kill)(proc.pid, signum)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, lines  # no traceback from a worker, no second line
    name = signal.Signals(signum).name
    assert lines[0].startswith(f"lanesim: interrupted by {name} at step "), lines[0]
    assert f"saved {out / CHECKPOINT_NAME} and {out / 'learning_curve.png'}" in lines[0]
    state = load_checkpoint(out)
    assert state["step"] >= logged and f"at step {state['step']} of 100000" in lines[0]
    assert (out / "learning_curve.png").stat().st_size > 0
    assert not list(out.glob(".*part*"))  # no temporary file left
    assert group_alive(proc.pid) == []  # the env workers went with it
    # The printed command continues the run (here to a few more steps than saved).
    command = shlex.split(lines[0].split("continue with: ")[1])
    assert command == ["lanesim", "train", "--resume", str(out)]
    more = state["step"] + 40
    resumed = subprocess.run(lanesim(*command[1:], "--steps", more), capture_output=True,
                             text=True, timeout=180)
    assert resumed.returncode == 0, resumed.stderr
    assert load_checkpoint(out)["step"] == more


# -- 4. --resume with --steps: the steps to have trained in all -----------------------


def _stop_at(step: int):
    """An ``on_step`` that sends this process SIGINT once ``step`` steps are trained."""
    def on_step(run):
        if run.step == step:
            os.kill(os.getpid(), signal.SIGINT)
    return on_step


@pytest.mark.sumo
def test_resume_with_fewer_steps_than_the_first_budget_stops_there(tmp_path, run_cli,
                                                                   tiny_scenario):
    from lanesim.agents.dqn.stopping import TrainingInterrupted

    out = tmp_path / "run"
    cfg = small_config(tiny_scenario, 1_000)
    with pytest.raises(TrainingInterrupted):  # a budget of 1000, stopped at step 100
        train(cfg, out, quiet=True, log=lambda *_: None, on_step=_stop_at(100))
    assert load_checkpoint(out)["step"] == 100
    result = run_cli("--quiet", "train", "--resume", out, "--steps", "160")
    assert result.status == 0, result.err
    assert f"resuming {out} at step 100: training on to 160 steps" in result.out
    state = load_checkpoint(out)
    assert state["step"] == 160 and state["config"]["total_steps"] == 160
    # Already there: refused, nothing changed.
    before = (out / CHECKPOINT_NAME).read_bytes()
    refused(run_cli("--quiet", "train", "--resume", out, "--steps", "120"),
            f"--resume {out}", "--steps 120 is not more than the 160 steps it has trained",
            "give --steps above 160")
    refused(run_cli("--quiet", "train", "--resume", out),
            "the run has trained all its 160 steps")
    assert (out / CHECKPOINT_NAME).read_bytes() == before


# -- 5. a full disk: one line, the last checkpoint whole ------------------------------


def _namespace_command() -> list[str] | None:
    """A command prefix that runs its command in a mount namespace of its own, where a
    tmpfs can be mounted (root: ``unshare -m``; others: a user namespace), or None."""
    if shutil.which("unshare") is None:
        return None
    prefix = ["unshare", "-m"] if os.geteuid() == 0 else ["unshare", "-rm"]
    probe = subprocess.run([*prefix, "sh", "-c", "mount -t tmpfs -o size=1m tmpfs /mnt"],
                           capture_output=True, text=True)
    return prefix if probe.returncode == 0 else None


def _on_small_disk(disk: Path, size: str, script: str) -> subprocess.CompletedProcess:
    """Run shell ``script`` with a fresh tmpfs of ``size`` mounted on ``disk``; the mount
    lives in a namespace of its own and is gone when the script ends."""
    prefix = _namespace_command()
    if prefix is None:
        pytest.skip("cannot mount a tmpfs here (no unshare, or no mount namespaces)")
    disk.mkdir()
    return subprocess.run([*prefix, "sh", "-c", f"mount -t tmpfs -o size={size} tmpfs "
                           f"{shlex.quote(str(disk))} && {script}"],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.sumo
def test_a_full_disk_during_training_is_one_line_and_keeps_the_last_checkpoint(
        tmp_path, tiny_scenario):
    # 5 MB: the first checkpoint (~3.3 MB) fits, the second cannot be written beside it.
    disk, seen = tmp_path / "disk", tmp_path / "seen"
    q = shlex.quote
    command = shlex.join(lanesim("train", tiny_scenario, *SMALL, "--steps", "400",
                                 "--checkpoint-every", "100", "--out", disk / "run"))
    done = _on_small_disk(disk, "5m", f"{command} 2> {q(str(tmp_path / 'err'))}; "
                          f"echo $? > {q(str(tmp_path / 'status'))}; "
                          f"cp -a {q(str(disk / 'run'))} {q(str(seen))}")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "status").read_text().strip() == "2"
    lines = (tmp_path / "err").read_text().strip().splitlines()
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(f"lanesim: error: {disk / 'run'}/"), line
    assert ": disk full (No space left on device)" in line, line
    assert "of step 100 is kept whole" in line
    assert f"continue with: lanesim train --resume {disk / 'run'}" in line
    assert sorted(p.name for p in seen.iterdir()) == ["checkpoint.pt", "config.json",
                                                      "training.csv"]  # no partial file
    assert load_checkpoint(seen)["step"] == 100
    text = (seen / "training.csv").read_text()
    assert text.endswith("\n")
    assert all(len(row) == len(TrainingLog.FIELDS) for row in csv.reader(text.splitlines()))


def test_a_log_row_that_does_not_fit_on_the_disk_is_taken_back_whole(tmp_path):
    # Rows are appended until the disk refuses one: the log keeps every whole row.
    script = f"""
import sys
from pathlib import Path
sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
from lanesim.agents.dqn.training import TrainingLog, WriteFailed
log = TrainingLog(Path(sys.argv[1]), resume=False)
row = {{k: "x" * 7 for k in TrainingLog.FIELDS}}
n = 0
try:
    while True:
        before = log.path.read_bytes()
        log.episode({{**row, "episode": n}})
        n += 1
except WriteFailed as err:
    assert log.path.read_bytes() == before, "a partial row was left"
    print(n, err.line())
"""
    (tmp_path / "fill.py").write_text(script)
    disk = tmp_path / "disk"
    done = _on_small_disk(disk, "16k", f"{shlex.quote(sys.executable)} "
                          f"{shlex.quote(str(tmp_path / 'fill.py'))} {shlex.quote(str(disk))}")
    assert done.returncode == 0, done.stderr
    rows, line = done.stdout.split(" ", 1)
    assert int(rows) > 10
    assert f"{disk / 'training.csv'}: disk full (No space left on device)" in line


def test_a_write_refused_by_the_device_is_one_error_naming_the_file():
    with pytest.raises(WriteFailed, match=r"^/dev/full: disk full \(No space left on device\)"):
        with writing(Path("/dev/full")), open("/dev/full", "wb", buffering=0) as f:
            f.write(b"row\n")


# -- 6. after a resume: the curve without the refill, the bar's ε as it is ------------


@pytest.mark.sumo
def test_after_a_resume_the_curve_skips_the_refill_and_the_bar_shows_epsilon_now(
        tmp_path, tiny_scenario, capsys):
    cfg = small_config(tiny_scenario, 200, epsilon_fraction=1.0)
    train(cfg, tmp_path, quiet=True, log=lambda *_: None)
    capsys.readouterr()
    train(dataclasses.replace(cfg, total_steps=400), tmp_path, resume=True,
          log=lambda *_: None)
    bar = capsys.readouterr().err
    log = pd.read_csv(tmp_path / "training.csv")
    refill_end = 200 + 60  # learning_starts steps of random actions after the resume
    after = log[log["step"] > 200]
    assert set(after.loc[after["step"] < refill_end, "phase"]) == {"refill"}
    assert set(after.loc[after["step"] >= refill_end, "phase"]) == {"train"}
    assert (after["phase"] == "refill").any()
    curve = TrainingLog.curve_rows(log)
    assert "refill" not in set(curve["phase"]) and (curve["step"] > refill_end).any()
    frames = [f for f in bar.replace("\r", "\n").splitlines() if "step" in f]
    last = frames[-1]
    assert last.startswith("Training") and "400/400" in last, last
    epsilon = load_checkpoint(tmp_path)["epsilon"]
    assert f"eps={epsilon:.2f}" in last, (last, epsilon)
    assert not [f for f in frames if f.startswith("Training") and "eps=1.00" in f]
    assert any(f.startswith("Refilling replay") for f in frames)


# -- 7. checkpoints that load safely but do not fit together --------------------------


def _edited(path: Path, out: Path, edit) -> Path:
    state = torch.load(path, weights_only=True)
    edit(state)
    torch.save(state, out)
    return out


def _set(key, value):
    def edit(state):
        state[key] = value
    return edit


def _weight(name, shape):
    def edit(state):
        state["online"][name] = torch.zeros(shape)
    return edit


def _drop_weight(name):
    def edit(state):
        del state["online"][name]
    return edit


def _signature(part, entry):
    def edit(state):
        state["observation_signature"][part] = entry
    return edit


MALFORMED = {
    "a weight of another shape": (_weight("head.weight", (5, 7)),
                                  "its 'online' weight 'head.weight' has shape (5, 7), its "
                                  "network (config and observation_signature) needs (5, 128)"),
    "a weight missing": (_drop_weight("body.0.bias"),
                         "its 'online' weights lack 'body.0.bias'"),
    "another n_actions": (_set("n_actions", 7),
                          "n_actions = 7, but lanesim's env has 5 actions"),
    "a signature of other rays": (_signature("sensor", [[4, 180], "float32"]),
                                  "'sensor_mlp.1.weight' has shape (128, 1440)"),
    "a signature that is no shape": (_signature("sensor", "4x360"),
                                     "observation_signature['sensor'] = '4x360' is not"),
    "an unknown observation part": (_signature("radar", [[4], "float32"]),
                                    "observation_signature has an unknown part 'radar'"),
    "bad shield keys": (_set("shield", {"range_m": 100.0, "rang_m": 5.0}),
                        "unknown key 'shield.rang_m' (did you mean 'range_m'?)"),
    "a bad image view": (_set("image_view", {"image_across_m": "wide"}),
                         "image_view = {'image_across_m': 'wide'} is not a table"),
}


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory, tiny_scenario) -> Path:
    return untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "good.pt", tiny_scenario)


@pytest.mark.parametrize("case", list(MALFORMED))
def test_eval_of_a_malformed_checkpoint_is_one_line_naming_it(tmp_path, run_cli,
                                                              tiny_scenario, good_checkpoint,
                                                              case):
    edit, fragment = MALFORMED[case]
    bad = _edited(good_checkpoint, tmp_path / "bad.pt", edit)
    out = tmp_path / "eval"
    refused(run_cli("eval", tiny_scenario, "--agent", f"dqn:{bad}", "--episodes", "1",
                    "--out", out), f"lanesim: error: {bad}: ", fragment)
    assert not out.exists()


@pytest.mark.parametrize("case", ["a weight of another shape", "bad shield keys"])
def test_a_batch_with_a_malformed_checkpoint_is_one_line_naming_it(tmp_path, run_cli,
                                                                   tiny_scenario,
                                                                   good_checkpoint, case):
    edit, fragment = MALFORMED[case]
    bad = _edited(good_checkpoint, tmp_path / "bad.pt", edit)
    spec = write_spec(tmp_path / "spec.toml", scenarios=[tiny_scenario], agents=[f"dqn:{bad}"],
                      seeds=[0], episodes=1)
    out = tmp_path / "out"
    refused(run_cli("batch", spec, "--out", out), str(bad), fragment)
    assert not out.exists()


def test_a_resume_from_a_checkpoint_without_its_training_state_is_one_line(tmp_path,
                                                                          run_cli,
                                                                          good_checkpoint):
    run = tmp_path / "run"
    run.mkdir()
    _edited(good_checkpoint, run / CHECKPOINT_NAME, _set("step", "many"))
    refused(run_cli("--quiet", "train", "--resume", run),
            f"{run / CHECKPOINT_NAME}: cannot resume from it: step = 'many'")


# -- 8. a raw pickle: the refusal alone, without torch's warning ----------------------


def test_a_raw_pickle_is_refused_in_exactly_one_line(tmp_path, tiny_scenario):
    import pickle

    raw = tmp_path / "raw.pt"
    raw.write_bytes(pickle.dumps({"format": "lanesim-dqn-1"}, protocol=4))
    done = subprocess.run(lanesim("eval", tiny_scenario, "--agent", f"dqn:{raw}", "--episodes",
                                  "1", "--out", tmp_path / "eval"),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        f"lanesim: error: {raw}: not a lanesim checkpoint (a raw pickle, not torch.save's "
        "format; it was not unpickled) (give a file written by 'lanesim train')"]


def test_the_warning_is_silenced_only_around_the_load(tmp_path):
    import pickle
    import warnings

    raw = tmp_path / "raw.pt"
    raw.write_bytes(pickle.dumps({"a": 1}, protocol=4))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(LanesimError, match="not a lanesim checkpoint"):
            load_checkpoint(raw)
        warnings.warn("ours", UserWarning, stacklevel=1)  # filters are back as they were
    assert [str(w.message) for w in caught] == ["ours"]


# -- 9. a checkpoint's missing observation: the CLI option that provides it -----------


def test_init_from_a_model_of_other_inputs_names_the_obs_option(tmp_path, run_cli,
                                                                tiny_scenario,
                                                                good_checkpoint):
    out = tmp_path / "run"
    refused(run_cli("train", tiny_scenario, "--obs", "image", "--init-from", good_checkpoint,
                    "--out", out),
            "checkpoint needs observation 'sensor' that the env does not provide",
            "train with --obs sensor", "[observation] sensor = true")
    assert not out.exists()
