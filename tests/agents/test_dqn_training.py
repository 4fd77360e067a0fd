"""DQN training for real (tiny budgets): each input kind, resume, mismatch errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from lanesim.agents.dqn.checkpoint import load_checkpoint
from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.train import train
from lanesim.cli import main
from tests.roads import short_highway3_scenario

TINY = {"episode": {"duration_s": 15.0}, "traffic": {"warmup_s": 20.0}}


@pytest.fixture(scope="module")
def tiny_scenario(tmp_path_factory):
    return short_highway3_scenario(tmp_path_factory.mktemp("scen"), 800, 20, 15)


def config(scenario: str, obs: str, arch: str = "compact", steps: int = 200) -> DQNConfig:
    return DQNConfig(scenario=scenario, obs=obs, arch=arch, total_steps=steps,
                     learning_starts=60, buffer_size=1_000, batch_size=8,
                     target_update_steps=50, checkpoint_every=100, test_episodes=0, seed=3)


@pytest.mark.sumo
@pytest.mark.parametrize(("obs", "arch"), [("image", "compact"), ("sensor", "compact"),
                                           ("both", "nature")])
def test_each_input_kind_trains_and_writes_a_checkpoint(tmp_path, tiny_scenario, obs, arch):
    ckpt = train(config(tiny_scenario, obs, arch), tmp_path, quiet=True, log=lambda *_: None)
    state = load_checkpoint(ckpt)
    assert state["step"] == 200 and state["updates"] > 0
    keys = set(state["observation_signature"])
    assert keys == {"image": {"image", "ego"}, "sensor": {"sensor", "ego"},
                    "both": {"image", "sensor", "ego"}}[obs]
    assert (tmp_path / "training.csv").read_text().count("\n") >= 2  # header + episodes
    assert (tmp_path / "learning_curve.png").exists()


@pytest.mark.sumo
def test_stop_and_resume_continues_from_the_checkpoint(tmp_path, tiny_scenario):
    cfg = config(tiny_scenario, "sensor", steps=100)
    train(cfg, tmp_path, quiet=True, log=lambda *_: None)
    saved = load_checkpoint(tmp_path)
    assert saved["step"] == 100
    # Resuming with a larger budget starts exactly from the saved state.
    seen = {}

    def spy(msg):
        seen.setdefault("log", []).append(msg)

    from lanesim.agents.dqn import learner as dqn

    original = dqn.Learner.update
    calls = []

    def first_update(self, batch):
        if not calls:
            calls.append({
                "updates": self.updates,
                "weights": {k: v.clone() for k, v in self.online.state_dict().items()},
                "optim_step": [s["step"].item() for s in self.optimizer.state.values()],
            })
        return original(self, batch)

    dqn.Learner.update = first_update
    try:
        train(dataclasses.replace(cfg, total_steps=2300), tmp_path, resume=True, quiet=True,
              log=spy)
    finally:
        dqn.Learner.update = original
    first = calls[0]
    assert first["updates"] == saved["updates"]
    for k, v in saved["online"].items():
        assert torch.equal(first["weights"][k], v)
    assert first["optim_step"] == [s["step"].item() for s in saved["optimizer"]["state"].values()]
    resumed = load_checkpoint(tmp_path)
    assert resumed["step"] == 2300 and resumed["updates"] > saved["updates"]
    assert resumed["epsilon"] < saved["epsilon"] or saved["epsilon"] == 1.0
    np.testing.assert_array_less(0, resumed["episode"])


@pytest.mark.sumo
def test_mismatched_checkpoint_is_refused_in_one_line(tmp_path, tiny_scenario, capsys):
    train(config(tiny_scenario, "sensor", steps=80), tmp_path / "run", quiet=True,
          log=lambda *_: None)
    ckpt = str(tmp_path / "run" / "checkpoint.pt")
    # The model reads 4×360 sensor stacks; a scenario with 2-frame stacks does not fit.
    other = tmp_path / "stack2.toml"
    other.write_text('[network]\nname = "highway3"\n[observation]\nstack = 2\n'
                     '[episode]\nduration_s = 5\n')
    code = main(["eval", str(other), "--agent", f"dqn:{ckpt}", "--episodes", "1",
                 "--out", str(tmp_path / "eval")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("lanesim: error: agent 'dqn:")
    assert "expects 'sensor' of shape (4, 360)" in err[0]
    assert not (tmp_path / "eval").exists()


def test_not_a_checkpoint_is_refused(tmp_path, capsys):
    bogus = tmp_path / "x.pt"
    bogus.write_text("hello")
    code = main(["eval", "highway3/light", "--agent", f"dqn:{bogus}", "--out",
                 str(tmp_path / "e")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not a lanesim checkpoint" in err[0]


@pytest.mark.sumo
def test_eval_runs_a_trained_checkpoint(tmp_path, tiny_scenario, capsys):
    train(config(tiny_scenario, "sensor", steps=80), tmp_path / "run", quiet=True,
          log=lambda *_: None)
    code = main(["--quiet", "eval", tiny_scenario, "--agent",
                 f"dqn:{tmp_path / 'run' / 'checkpoint.pt'}", "--episodes", "1",
                 "--out", str(tmp_path / "eval")])
    assert code == 0
    assert (tmp_path / "eval" / "episodes.csv").read_text().count("\n") == 2


@pytest.mark.sumo
def test_transfer_learning_with_frozen_convolutions(tmp_path, tiny_scenario):
    source = train(config(tiny_scenario, "image", steps=80), tmp_path / "source", quiet=True,
                   log=lambda *_: None)
    cfg = dataclasses.replace(config(tiny_scenario, "image", steps=200), freeze_conv=True)
    target = train(cfg, tmp_path / "target", init_from=str(source), quiet=True,
                   log=lambda *_: None)
    before, after = load_checkpoint(source)["online"], load_checkpoint(target)["online"]
    conv = [k for k in before if k.startswith("conv.")]
    head = [k for k in before if k.startswith("head.")]
    assert conv and head
    for k in conv:  # frozen: exactly the source's weights
        assert torch.equal(before[k], after[k])
    assert any(not torch.equal(before[k], after[k]) for k in head)  # the rest learned on


@pytest.mark.sumo
def test_resume_drops_log_rows_written_after_its_checkpoint(tmp_path, tiny_scenario):
    import shutil

    import pandas as pd

    cfg = config(tiny_scenario, "sensor", steps=100)
    train(cfg, tmp_path, quiet=True, log=lambda *_: None)
    shutil.copyfile(tmp_path / "checkpoint.pt", tmp_path / "at100.pt")
    # A run that went on to 250 steps and logged episodes, then died before its
    # next checkpoint: put back the step-100 checkpoint it would have left.
    train(dataclasses.replace(cfg, total_steps=250), tmp_path, resume=True, quiet=True,
          log=lambda *_: None)
    after = pd.read_csv(tmp_path / "training.csv")
    assert (after["step"] > 100).any()
    shutil.copyfile(tmp_path / "at100.pt", tmp_path / "checkpoint.pt")
    train(dataclasses.replace(cfg, total_steps=250), tmp_path, resume=True, quiet=True,
          log=lambda *_: None)
    log = pd.read_csv(tmp_path / "training.csv")
    episodes = log.loc[log["phase"].isin(("observe", "refill", "train")), "episode"].tolist()
    assert episodes == list(range(1, len(episodes) + 1))  # each episode once, in order
    assert log["step"].is_monotonic_increasing
    assert load_checkpoint(tmp_path)["episode"] == episodes[-1]


def _worker_threads(scenario, queue):
    import cv2

    from lanesim.agents.dqn.envs import make_env

    with make_env(scenario, {}, worker=True)() as env:
        env.reset(seed=1)
        queue.put((cv2.getNumThreads(), torch.get_num_threads()))


@pytest.mark.sumo
def test_an_env_worker_process_keeps_opencv_and_torch_to_one_thread(tiny_scenario):
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_worker_threads, args=(tiny_scenario, queue))
    proc.start()
    try:
        assert queue.get(timeout=120) == (1, 1)
    finally:
        proc.join(timeout=60)
    assert proc.exitcode == 0


@pytest.mark.sumo
def test_two_env_processes_train_while_the_learner_updates(tmp_path, tiny_scenario):
    cfg = dataclasses.replace(config(tiny_scenario, "sensor", steps=160), num_envs=2)
    ckpt = train(cfg, tmp_path, quiet=True, log=lambda *_: None)
    state = load_checkpoint(ckpt)
    # 100 steps after the 60 observing ones, one update per 4 steps.
    assert state["step"] == 160 and state["updates"] == 25
    import pandas as pd

    log = pd.read_csv(tmp_path / "training.csv")
    assert set(log["actor"]) == {0, 1}


@pytest.mark.sumo
@pytest.mark.parametrize("lag", [0, 8], ids=["inline learner", "learner thread"])
def test_the_same_config_and_seed_train_the_same_weights(tmp_path, tiny_scenario, lag):
    """Seeded before the networks are made: two runs of one config are identical, and
    another seed gives other weights — also with the learner in its own thread, whose
    timing differs from run to run."""
    cfg = dataclasses.replace(config(tiny_scenario, "sensor", steps=120), learner_lag=lag)
    runs = [load_checkpoint(train(c, tmp_path / name, quiet=True, log=lambda *_: None))
            for name, c in (("a", cfg), ("b", cfg),
                            ("c", dataclasses.replace(cfg, seed=4)))]
    a, b, c = (r["online"] for r in runs)
    assert runs[0]["updates"] > 0
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


@pytest.mark.sumo
def test_the_learner_thread_runs_the_inline_schedule(tmp_path, tiny_scenario):
    """With every action random (ε = 1 throughout) nothing depends on the acting
    weights, so the thread must do exactly the inline trainer's work: the same
    batches, updates and target copies, in the same order — the same weights."""
    cfg = dataclasses.replace(config(tiny_scenario, "both", steps=140), epsilon_start=1.0,
                              epsilon_end=1.0)
    inline, threaded = (
        load_checkpoint(train(dataclasses.replace(cfg, learner_lag=lag), tmp_path / str(lag),
                              quiet=True, log=lambda *_: None)) for lag in (0, 8))
    assert inline["updates"] == threaded["updates"] == (140 - 60) // 4
    for net in ("online", "target"):
        assert all(torch.equal(inline[net][k], threaded[net][k]) for k in inline[net])


@pytest.mark.sumo
def test_a_failing_learner_thread_stops_training_with_its_error(tmp_path, tiny_scenario,
                                                                monkeypatch):
    from lanesim.agents.dqn import learner as dqn

    def broken(self, batch):
        raise FloatingPointError("loss is nan")

    monkeypatch.setattr(dqn.Learner, "update", broken)
    with pytest.raises(RuntimeError, match="learner thread failed") as err:
        train(dataclasses.replace(config(tiny_scenario, "sensor", steps=200), learner_lag=8),
              tmp_path, quiet=True, log=lambda *_: None)
    assert isinstance(err.value.__cause__, FloatingPointError)


@pytest.mark.sumo
def test_a_run_with_the_learner_thread_resumes_as_an_inline_one_does(tmp_path, tiny_scenario):
    """Stopped between two publications of the acting weights (10 updates) and resumed:
    the same refill, the same updates as inline."""
    counts = {}
    for lag in (0, 8):
        cfg = dataclasses.replace(config(tiny_scenario, "sensor", steps=102), learner_lag=lag)
        train(cfg, tmp_path / str(lag), quiet=True, log=lambda *_: None)
        assert load_checkpoint(tmp_path / str(lag))["updates"] == 10
        train(dataclasses.replace(cfg, total_steps=170), tmp_path / str(lag), resume=True,
              quiet=True, log=lambda *_: None)
        state = load_checkpoint(tmp_path / str(lag))
        counts[lag] = (state["step"], state["updates"])
    assert counts[8] == counts[0] and counts[0][0] == 170 and counts[0][1] > 10


@pytest.mark.sumo
@pytest.mark.parametrize("placement", ["spread", "together"])
def test_training_on_egos_of_one_sumo_is_deterministic_per_seed(tmp_path, tiny_scenario,
                                                                placement):
    cfg = dataclasses.replace(config(tiny_scenario, "sensor", steps=240), num_envs=3,
                              vector_env="egos", placement=placement)
    weights = []
    for run in ("a", "b"):
        ckpt = train(cfg, tmp_path / run, quiet=True, log=lambda *_: None)
        state = load_checkpoint(ckpt)
        assert state["step"] == 240 and state["updates"] > 0
        weights.append(state["online"])
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    other = train(dataclasses.replace(cfg, seed=4), tmp_path / "c", quiet=True,
                  log=lambda *_: None)
    assert not all(torch.equal(weights[0][k], load_checkpoint(other)["online"][k])
                   for k in weights[0])
