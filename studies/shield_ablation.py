"""What the safety layer does for a DQN that drives without SUMO's guard: the same
checkpoint on the same seeds with its layer (as it ships) and without it.

``highway3/dense`` (or ``--scenario``) with ``ego.safety = "none"``, batch seeds
``--seeds A-B`` (episode 0 of each, SUMO seed 1000·s as in batches), 120 s
episodes. Prints per variant the collision-episode rate with its 95 % Wilson
interval and the mean speed, and the paired speed difference (with − without)
with its 95 % t interval. Without the layer an episode ends at its first
collision, so its speed is over a shorter drive. Run:
``.venv/bin/python studies/shield_ablation.py [--checkpoint CKPT] [--seeds 100-199]``.
"""

from __future__ import annotations

import argparse
import platform

from lanesim.agents.dqn.checkpoint import SAFE_CHECKPOINT
from lanesim.agents.dqn.policy import load_policy, policy_overrides
from lanesim.env import LanesimEnv
from lanesim.env.episode import run_episode
from lanesim.experiments.report.stats import mean_interval, wilson_interval


def seed_range(text: str) -> range:
    first, _, last = text.partition("-")
    return range(int(first), int(last or first) + 1)


def drive(checkpoint: str, scenario: str, seeds: range, layer: bool) -> list[dict]:
    overrides = policy_overrides(checkpoint)
    overrides.setdefault("ego", {})["safety"] = "none"
    with LanesimEnv(scenario, overrides=overrides) as env:
        policy = load_policy(checkpoint, env.observation_space)
        if policy.shield is None and layer:
            raise SystemExit(f"{checkpoint} was not trained behind the safety layer")
        if not layer:
            policy.shield = None  # the network alone picks among the env's actions
        return [run_episode(env, policy, seed, 0) for seed in seeds]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default=str(SAFE_CHECKPOINT))
    parser.add_argument("--scenario", default="highway3/dense")
    parser.add_argument("--seeds", type=seed_range, default=seed_range("100-199"))
    args = parser.parse_args()
    rows = {name: drive(args.checkpoint, args.scenario, args.seeds, layer)
            for name, layer in (("with layer", True), ("network alone", False))}
    print(f"{args.checkpoint} on {args.scenario}, safety none, seeds "
          f"{args.seeds.start}-{args.seeds.stop - 1} ({platform.node()})")
    print(f"{'variant':<15} {'collision episodes':>30} {'speed km/h':>20} {'lane changes/km':>16}")
    for name, variant in rows.items():
        crashed = sum(r["collisions"] > 0 for r in variant)
        low, high = wilson_interval(crashed, len(variant))
        mean, lo, hi = mean_interval([r["avg_speed_kmh"] for r in variant])
        lc, _, _ = mean_interval([r["lane_changes_per_km"] for r in variant])
        rate = f"{crashed}/{len(variant)} ({100 * low:.1f}–{100 * high:.1f} %)"
        print(f"{name:<15} {rate:>30} {f'{mean:.1f} ± {(hi - lo) / 2:.1f}':>20} {lc:>16.2f}")
    diff = [a["avg_speed_kmh"] - b["avg_speed_kmh"]
            for a, b in zip(rows["with layer"], rows["network alone"], strict=True)]
    mean, lo, hi = mean_interval(diff)
    print(f"paired speed difference (with − without): {mean:+.1f} km/h "
          f"(95 % interval {lo:+.1f} to {hi:+.1f})")


if __name__ == "__main__":
    main()
