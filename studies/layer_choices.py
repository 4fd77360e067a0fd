"""What a checkpoint trained behind its safety layer picks, and how its Q values look.

Drives each ``--checkpoint`` behind its layer on ``highway3/dense`` with
``ego.safety = "none"`` (batch seeds ``--seeds A-B``, episode 0 of each: SUMO seed
1000·s) and prints, over every decision: how often each action is chosen, how often
the layer allows it, how often FASTER was allowed but not chosen, the median of
Q(FASTER) − Q(IDLE) where FASTER was allowed, the mean Q value, and how often the
network's own greedy action (without the layer) is one the layer masks. Run:
``.venv/bin/python studies/layer_choices.py --seeds 600-602 --checkpoint A.pt --checkpoint B.pt``.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from lanesim.agents.dqn.policy import load_policy, policy_overrides
from lanesim.agents.shield import shielded
from lanesim.env import LanesimEnv


def drive(checkpoint: str, seeds: range) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(actions, layer masks, Q values) of every decision behind the layer."""
    overrides = policy_overrides(checkpoint)
    overrides.setdefault("ego", {})["safety"] = "none"
    actions, masks, values = [], [], []
    with LanesimEnv("highway3/dense", overrides=overrides) as env:
        policy = load_policy(checkpoint, env.observation_space)
        if policy.shield is None:
            raise SystemExit(f"{checkpoint} was not trained behind the safety layer")
        for seed in seeds:
            obs, info = env.reset(seed=1000 * seed)
            done = False
            while not done:
                masks.append(shielded(info["action_mask"],
                                      policy.shield.mask(obs["sensor"], obs["ego"])))
                with torch.no_grad():
                    batch = {k: torch.as_tensor(obs[k][None]) for k in policy.signature}
                    values.append(policy.net(batch)[0].numpy())
                actions.append(policy.act(obs, info))
                obs, _, terminated, truncated, info = env.step(actions[-1])
                done = terminated or truncated
    return np.array(actions), np.array(masks), np.array(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", action="append", required=True)
    parser.add_argument("--seeds", default="600-602")
    args = parser.parse_args()
    first, _, last = args.seeds.partition("-")
    seeds = range(int(first), int(last or first) + 1)
    torch.set_num_threads(1)
    print("chosen / allowed: LANE_LEFT IDLE LANE_RIGHT FASTER SLOWER")
    for checkpoint in args.checkpoint:
        action, mask, q = drive(checkpoint, seeds)
        chosen = np.bincount(action, minlength=5) / len(action)
        alone = q.argmax(axis=1)
        unsafe_alone = ~mask[np.arange(len(alone)), alone]
        faster_ok = mask[:, 3]
        print(f"{checkpoint}: {len(action)} decisions")
        print(f"  chosen  {' '.join(f'{x:.2f}' for x in chosen)}")
        print(f"  allowed {' '.join(f'{x:.2f}' for x in mask.mean(axis=0))}")
        print(f"  FASTER allowed but not chosen: {(faster_ok & (action != 3)).mean():.2f} of "
              f"decisions; median Q(FASTER) − Q(IDLE) where allowed: "
              f"{np.median((q[:, 3] - q[:, 1])[faster_ok]):+.2f}")
        print(f"  mean Q {q.mean():.1f}; the network's own greedy action is masked in "
              f"{unsafe_alone.mean():.1%} of decisions")


if __name__ == "__main__":
    main()
