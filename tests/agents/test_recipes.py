"""The training recipes: the ablation's variants each change one thing of its base."""

from __future__ import annotations

import dataclasses

from lanesim.agents.dqn.recipes import ABLATION, ABLATION_BASE, GUARDED


def changed(cfg, base) -> dict:
    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
            if getattr(cfg, f.name) != getattr(base, f.name)}


def test_the_ablation_base_is_the_guarded_recipe_with_one_env_in_the_process():
    assert changed(ABLATION_BASE, GUARDED) == {"num_envs": 1}
    assert ABLATION["base"] is ABLATION_BASE


def test_each_ablation_variant_changes_one_part_of_the_base():
    parts = {name: changed(cfg, ABLATION_BASE) for name, cfg in ABLATION.items()}
    assert parts == {
        "base": {},
        "per": {"per": True},
        "nstep3": {"n_step": 3},
        "deepset": {"obs": "sensor+kinematics", "kinematics_encoder": "deepset"},
        "long": {"total_steps": 600_000, "checkpoint_every": 50_000},
    }


def test_the_taught_recipe_is_safe_alone_with_the_keep_left_teacher_at_margin_1():
    from lanesim.agents.dqn.recipes import SAFE_ALONE, SAFE_TAUGHT

    assert SAFE_TAUGHT.teacher == "keep_left" and SAFE_ALONE.teacher == "layer"
    assert SAFE_TAUGHT.mask_margin == 1.0
    assert dataclasses.replace(SAFE_TAUGHT, teacher="layer",
                               mask_margin=SAFE_ALONE.mask_margin) == SAFE_ALONE
