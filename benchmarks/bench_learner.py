"""Time of one DQN ``Learner.update`` and of each lever that makes it cheaper.

No SUMO: a replay memory is filled with random frames of the default
observation shapes (80×80×4 image, 4×360 sensor, 6-value ego), and updates of
the default config (batch 32, Double DQN, Huber, clipping, Adam) are timed.
For each input kind the first row is the update as it was (compact network
revision 1, per-parameter Adam, NCHW convolutions, images scaled in every
forward pass, one torch thread); the next rows change one lever each; the last
rows are ``Learner.update`` as shipped, on 1 and 2 threads. Replay sampling is
timed apart (it is the learner's work too). Each cell is the median of
``--repeats`` repeats, each the median of ``--updates`` updates.
Run: ``.venv/bin/python benchmarks/bench_learner.py [--repeats 5 --updates 40]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.learner import Learner
from lanesim.agents.dqn.replay import ReplayMemory

SIGNATURES = {
    "image+sensor": {"image": [[4, 80, 80], "uint8"], "sensor": [[4, 360], "float32"],
                     "ego": [[6], "float32"]},
    "sensor": {"sensor": [[4, 360], "float32"], "ego": [[6], "float32"]},
    "image": {"image": [[4, 80, 80], "uint8"], "ego": [[6], "float32"]},
}
BEFORE = {"net_version": 1, "threads": 1, "fused_adam": False, "channels_last": False,
          "scale_once": False, "target_mode": "no_grad"}
LEVERS = [
    ("as before (revision 1)", {}),
    ("2 torch threads", {"threads": 2}),
    ("target in inference_mode", {"target_mode": "inference_mode"}),
    ("images scaled once per batch", {"scale_once": True}),
    ("channels-last convolutions", {"channels_last": True}),
    ("fused Adam", {"fused_adam": True}),
    ("leaner network (revision 2)", {"net_version": 2}),
]


def filled_memory(signature: dict, transitions: int, rng: np.random.Generator) -> ReplayMemory:
    memory = ReplayMemory(transitions + 10, signature)

    def observation() -> dict[str, np.ndarray]:
        obs = {"ego": rng.random(6, dtype=np.float32)}
        if "image" in signature:
            obs["image"] = rng.integers(0, 256, (4, 80, 80), dtype=np.uint8)
        if "sensor" in signature:
            obs["sensor"] = rng.random((4, 360), dtype=np.float32)
        return obs

    memory.add_observation(0, observation(), first=True)
    for t in range(transitions):
        memory.add_transition(0, int(rng.integers(5)), 1.0, t % 200 == 199, observation())
    return memory


def tensors(obs: dict[str, np.ndarray], scale_once: bool, channels_last: bool) -> dict:
    out = {k: torch.as_tensor(v) for k, v in obs.items()}
    if "image" in out and not channels_last:  # the frame-first batches of before
        out["image"] = out["image"].contiguous()
    if "image" in out and scale_once:  # else the network scales uint8 in every forward
        out["image"] = out["image"].float().mul_(1 / 255)
        if channels_last:
            out["image"] = out["image"].contiguous(memory_format=torch.channels_last)
    return out


def variant_update(learner: Learner, batch: dict, lever: dict) -> float:
    """Learner.update with each lever switchable (the shipped one has them all on)."""
    cfg = learner.cfg
    mode = torch.inference_mode if lever["target_mode"] == "inference_mode" else torch.no_grad
    nxt = tensors(batch["next_obs"], lever["scale_once"], lever["channels_last"])
    with mode():
        best = learner.online(nxt).argmax(dim=1, keepdim=True)
        next_q = learner.target(nxt).gather(1, best).squeeze(1)
        done = torch.as_tensor(batch["terminated"], dtype=torch.float32)
        y = torch.as_tensor(batch["reward"]) + cfg.gamma * (1.0 - done) * next_q
    y = y.clone()  # an inference tensor cannot be saved for backward
    q = learner.online(tensors(batch["obs"], lever["scale_once"], lever["channels_last"]))
    action = torch.as_tensor(batch["action"]).unsqueeze(1)
    loss = F.smooth_l1_loss(q.gather(1, action).squeeze(1), y)
    learner.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(learner.online.parameters(), cfg.max_grad_norm)
    learner.optimizer.step()
    return float(loss.item())


def variant_learner(signature: dict, lever: dict) -> Learner:
    learner = Learner(DQNConfig(net_version=lever["net_version"]), signature, 5)
    if not lever["fused_adam"]:
        learner.optimizer = torch.optim.Adam(learner.online.parameters(),
                                             lr=learner.cfg.learning_rate,
                                             eps=learner.cfg.adam_eps)
    if not lever["channels_last"]:
        for net in (learner.online, learner.target):
            net.channels_last = False
            if net.conv is not None:
                net.conv.to(memory_format=torch.contiguous_format)
    return learner


def median_ms(update, memory: ReplayMemory, updates: int, repeats: int,
              rng: np.random.Generator) -> float:
    medians = []
    for _ in range(repeats):
        for _ in range(3):  # warm-up: first calls pick kernels and allocate
            update(memory.sample(32, rng, gamma=0.99))
        times = []
        for _ in range(updates):
            batch = memory.sample(32, rng, gamma=0.99)
            t0 = time.perf_counter()
            update(batch)
            times.append(time.perf_counter() - t0)
        medians.append(statistics.median(times))
    return statistics.median(medians) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--updates", type=int, default=40)
    parser.add_argument("--inputs", nargs="+", default=list(SIGNATURES), choices=SIGNATURES)
    args = parser.parse_args()
    print(f"one Learner.update, batch 32, default config; ms, median of {args.repeats} × "
          f"{args.updates} updates; {platform.machine()}, {torch.__version__}, "
          f"{torch.get_num_threads()} cores seen by torch")
    rows = []
    for inputs in args.inputs:
        signature = SIGNATURES[inputs]
        rng = np.random.default_rng(0)
        memory = filled_memory(signature, 3000, rng)
        torch.set_num_threads(1)
        t0 = time.perf_counter()
        for _ in range(args.updates):
            memory.sample(32, rng, gamma=0.99)
        sample_ms = (time.perf_counter() - t0) / args.updates * 1e3
        base = None
        for name, change in LEVERS:
            if inputs == "sensor" and change.keys() & {"channels_last", "scale_once"}:
                continue  # no image: nothing to change
            lever = {**BEFORE, **change}
            torch.set_num_threads(lever["threads"])
            torch.manual_seed(0)
            learner = variant_learner(signature, lever)
            ms = median_ms(lambda b, lr=learner, lv=lever: variant_update(lr, b, lv), memory,
                           args.updates, args.repeats, rng)
            base = base or ms
            rows.append((inputs, name, ms, base / ms))
        for threads in (1, 2):
            torch.set_num_threads(threads)
            torch.manual_seed(0)
            cfg = dataclasses.replace(DQNConfig(), torch_threads=threads)
            learner = Learner(cfg, signature, 5)
            ms = median_ms(learner.update, memory, args.updates, args.repeats, rng)
            rows.append((inputs, f"shipped Learner.update, {threads} thread(s)", ms, base / ms))
        rows.append((inputs, "replay sample (batch 32, not in the rows above)", sample_ms,
                     float("nan")))
    print(f"| {'inputs':12s} | {'variant':48s} | {'ms':>6s} | {'speed-up':>8s} |")
    print(f"|{'-' * 14}|{'-' * 50}|{'-' * 8}|{'-' * 10}|")
    for inputs, name, ms, gain in rows:
        gain_text = "" if gain != gain else f"{gain:.2f}×"
        print(f"| {inputs:12s} | {name:48s} | {ms:6.2f} | {gain_text:>8s} |")


if __name__ == "__main__":
    main()
