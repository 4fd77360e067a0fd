"""DQN checkpoints: writing, loading safely, and checking the fit.

A checkpoint is data, never code: it holds only tensors and plain Python values
(dicts, lists, tuples, str, int, float, bool, None) and is loaded with
``torch.load(..., weights_only=True)``, so a crafted file cannot run anything
while it is read. Anything that is not a lanesim checkpoint — another pickle, a
file of the wrong kind, a dict without its ``config`` — is refused as one
:class:`~lanesim.core.errors.LanesimError` line. The greedy policy that drives
from a checkpoint is :mod:`lanesim.agents.dqn.policy`.

The observation's shapes must match the env's (:func:`check_signature`). What a
shape cannot tell — the ground the image covers (``[observation] image_across_m``,
``image_along_m``, ``image_ahead_fraction``; 80×80 whatever the extent) — is
recorded as ``image_view`` and handed to the env an agent is evaluated in
(:func:`policy_overrides`), like the observation parts.

A file that loads safely can still be wrong (edited, or cut from another run):
:func:`load_checkpoint` checks that its parts fit together — the observation
signature's form, ``n_actions``, every weight's shape against the network its
config and signature describe, the safety layer's and the image's settings — and
names the file and the first thing wrong, before anything uses it.
"""

from __future__ import annotations

import dataclasses
import io
import math
import pickle
import random
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from lanesim.agents.dqn.config import DQNConfig
from lanesim.agents.dqn.envs import scenario_overrides
from lanesim.agents.dqn.networks import make_network
from lanesim.agents.shield import ShieldConfig, shield_config_for
from lanesim.core.atomic import atomic_open
from lanesim.core.bundled import checkpoint_path
from lanesim.core.config import build
from lanesim.core.errors import LanesimError
from lanesim.core.scenario import load_scenario
from lanesim.env.actions import Action

CHECKPOINT_NAME = "checkpoint.pt"
BUNDLED_CHECKPOINT = checkpoint_path("dqn_highway3_dense.pt")
#: The bundled model that drives without SUMO's guard, behind its own safety layer
#: (:mod:`lanesim.agents.shield`); the ``dqn_safe`` agent.
SAFE_CHECKPOINT = checkpoint_path("dqn_safe_highway3_dense.pt")
#: Bundled agent name → its checkpoint.
BUNDLED = {"dqn": BUNDLED_CHECKPOINT, "dqn_safe": SAFE_CHECKPOINT,
           "dqn_nolayer": SAFE_CHECKPOINT}  # dqn_safe's network without its layer
#: The image of a checkpoint that records none: the full frame's ground, ego centred
#: (all there was before the extent could be set).
LEGACY_IMAGE_VIEW = {"image_across_m": 0.0, "image_along_m": 0.0, "image_ahead_fraction": 0.5}
FORMAT = "lanesim-dqn-1"
REQUIRED = ("config", "observation_signature", "n_actions", "online")
NOT_OURS_HINT = "give a file written by 'lanesim train'"
#: Each observation part's rank and dtype, as the env gives it (the network reads the
#: first four; a scenario may add the others).
SIGNATURE_FORMS = {"image": (3, "uint8"), "sensor": (2, "float32"), "ego": (1, "float32"),
                   "kinematics": (2, "float32"), "occupancy_grid": (3, "float32"),
                   "time_to_collision": (3, "float32")}


def space_signature(space: gym.spaces.Dict) -> dict[str, list]:
    """What a checkpoint must match: each observation key's shape and dtype."""
    return {k: [list(s.shape), str(s.dtype)] for k, s in space.spaces.items()}


def training_scenario(cfg):
    """The scenario ``cfg``'s run trains in: its file with the config's env settings."""
    return load_scenario(cfg.scenario, scenario_overrides(cfg))


def image_view(cfg) -> dict[str, float]:
    """The ground the image of ``cfg``'s training env covers, in metres (0s resolved)."""
    obs = training_scenario(cfg).observation
    across_m, along_m = obs.image_ground_m
    return {"image_across_m": across_m, "image_along_m": along_m,
            "image_ahead_fraction": obs.image_ahead_fraction}


def shield_settings(cfg) -> dict[str, float]:
    """The safety layer's settings for ``cfg``'s training scenario
    (:mod:`lanesim.agents.shield`)."""
    return dataclasses.asdict(shield_config_for(training_scenario(cfg)))


def save_checkpoint(path: Path, learner, cfg, signature: dict, step: int, episode: int,
                    epsilon: float, rng: np.random.Generator, n_actions: int) -> Path:
    """Write atomically (:func:`lanesim.core.atomic.atomic_open`), plain types only."""
    state = {
        "format": FORMAT, "config": dataclasses.asdict(cfg),
        "observation_signature": signature, "n_actions": int(n_actions),
        "online": learner.online.state_dict(), "target": learner.target.state_dict(),
        "optimizer": learner.optimizer.state_dict(), "updates": int(learner.updates),
        "step": int(step), "episode": int(episode), "epsilon": float(epsilon),
        "rng": {"numpy": rng.bit_generator.state, "python": random.getstate(),
                "torch": torch.get_rng_state()},
    }
    if "image" in signature:
        state["image_view"] = image_view(cfg)
    if cfg.shield:  # the policy drives behind the same layer wherever it is loaded
        state["shield"] = shield_settings(cfg)
    # Serialised in memory first, then written by Python's file I/O: a full disk is then
    # an OSError with its errno (ENOSPC), where torch's writer raises a RuntimeError
    # that says only "file write failed"; the atomic write leaves no partial file.
    data = io.BytesIO()
    torch.save(state, data)
    with atomic_open(path, "wb") as f:
        f.write(data.getbuffer())
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint's contents (plus ``path``); refuses anything else in one line."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.is_file():
        raise LanesimError(path, "no such checkpoint", "give a checkpoint.pt or its folder")
    try:
        with warnings.catch_warnings():
            # torch warns (two lines) about a raw pickle's protocol before refusing it;
            # the refusal below says what matters, in one.
            warnings.simplefilter("ignore", UserWarning)
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        # weights_only refuses any Python object (a class, a function): a checkpoint
        # never holds one, and unpickling it would run the file's code.
        what = type(err).__name__
        if isinstance(err, pickle.UnpicklingError) and "Weights only" in str(err):
            what = ("it holds Python objects, which were not loaded"
                    if "Unsupported global" in str(err)
                    else "a raw pickle, not torch.save's format; it was not unpickled")
        raise LanesimError(path, f"not a lanesim checkpoint ({what})", NOT_OURS_HINT) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise LanesimError(path, "not a lanesim checkpoint", NOT_OURS_HINT)
    missing = [key for key in REQUIRED if key not in state]
    if missing:
        raise LanesimError(path, f"checkpoint has no {', '.join(map(repr, missing))}",
                           NOT_OURS_HINT)
    if not isinstance(state["config"], dict):
        raise LanesimError(path, "checkpoint's 'config' is not a table", NOT_OURS_HINT)
    state["path"] = path
    _check_parts(state, path)
    return state


def _check_parts(state: dict[str, Any], path: Path) -> None:
    """Refuse a checkpoint whose parts do not fit together, naming the first misfit."""
    def bad(what: str) -> LanesimError:
        return LanesimError(path, what, "give an unmodified file written by 'lanesim train'")

    cfg = checkpoint_config(state)
    signature = state["observation_signature"]
    if not isinstance(signature, dict) or not signature:
        raise bad("observation_signature is not a table of observation parts")
    for key, entry in signature.items():
        if key not in SIGNATURE_FORMS:
            raise bad(f"observation_signature has an unknown part {key!r} (lanesim's: "
                      f"{', '.join(SIGNATURE_FORMS)})")
        rank, dtype = SIGNATURE_FORMS[key]
        if (not isinstance(entry, list | tuple) or len(entry) != 2
                or not isinstance(entry[0], list | tuple) or len(entry[0]) != rank
                or not all(type(n) is int and n >= 1 for n in entry[0]) or entry[1] != dtype):
            raise bad(f"observation_signature[{key!r}] = {entry!r} is not [shape of {rank} "
                      f"positive sizes, {dtype!r}]")
    n_actions = state["n_actions"]
    if type(n_actions) is not int or n_actions != len(Action):
        raise bad(f"n_actions = {n_actions!r}, but lanesim's env has {len(Action)} actions")
    with torch.device("meta"):  # shapes only: no memory for the weights
        wanted = {k: tuple(v.shape) for k, v in
                  make_network(cfg, signature, n_actions).state_dict().items()}
    for net in ("online", "target"):
        if net in state:
            _check_weights(state[net], wanted, net, bad)
    if "shield" in state:
        if not isinstance(state["shield"], dict):
            raise bad("its 'shield' settings are not a table")
        build(ShieldConfig, state["shield"], f"{path}::shield")
    if "image_view" in state:
        view = state["image_view"]
        if (not isinstance(view, dict) or set(view) != set(LEGACY_IMAGE_VIEW)
                or not all(type(v) in (int, float) and math.isfinite(v) for v in view.values())):
            raise bad(f"image_view = {view!r} is not a table of finite numbers "
                      f"{', '.join(LEGACY_IMAGE_VIEW)}")


def _check_weights(weights: Any, wanted: dict[str, tuple], net: str, bad) -> None:
    """``weights`` (a state dict) against the shapes of the network they belong to."""
    if not isinstance(weights, dict):
        raise bad(f"its '{net}' weights are not a table of tensors")
    for name in wanted:
        if name not in weights:
            raise bad(f"its '{net}' weights lack {name!r}, which its network has")
    for name, tensor in weights.items():
        if name not in wanted:
            raise bad(f"its '{net}' weights hold {name!r}, which its network does not have")
        if not isinstance(tensor, torch.Tensor):
            raise bad(f"its '{net}' weight {name!r} is not a tensor")
        if tuple(tensor.shape) != wanted[name]:
            raise bad(f"its '{net}' weight {name!r} has shape {tuple(tensor.shape)}, its "
                      f"network (config and observation_signature) needs {wanted[name]}")


def checkpoint_config(state: dict) -> DQNConfig:
    """The run's :class:`~lanesim.agents.dqn.config.DQNConfig`, checked by its rules; a checkpoint
    from before the compact network's revisions were numbered holds revision 1, one from
    before the pipelined learner updated inline."""
    where = state.get("path", "checkpoint")
    fields = {f.name for f in dataclasses.fields(DQNConfig)}
    config = dict(state["config"])
    unknown = sorted(set(config) - fields)
    if unknown:
        raise LanesimError(where, f"config has unknown keys {', '.join(unknown)}",
                           "it was written by a newer lanesim; update lanesim")
    config.setdefault("net_version", 1)
    if config.get("arch") == "seed":  # the Nature network's name before 0.2
        config["arch"] = "nature"
    config.setdefault("learner_lag", 0)  # before the pipelined learner: updates inline
    try:
        return DQNConfig(**config)
    except LanesimError as err:  # named after the file, not the 'train' command
        raise LanesimError(where, f"config: {err.what}", err.hint) from None


def check_signature(state: dict, space: gym.spaces.Dict, where: str,
                    training: bool = False) -> None:
    """Refuse a checkpoint whose inputs the env does not provide in the same shape.

    ``training``: the env is a ``lanesim train`` run's (``--init-from``), whose
    observation parts ``--obs`` chooses; otherwise the scenario's ``[observation]``.
    """
    wanted = state["observation_signature"]
    have = space_signature(space)
    for key, (shape, dtype) in wanted.items():
        if key not in have:
            obs = checkpoint_config(state).obs
            hint = (f"the model was trained with --obs {obs}: train with --obs {obs}, which "
                    f"sets the scenario's [observation] {key} = true" if training else
                    f"set [observation] {key} = true in the scenario (the model was trained "
                    f"with --obs {obs})")
            raise LanesimError(where, f"checkpoint needs observation '{key}' that the env "
                               "does not provide", hint)
        if have[key] != [shape, dtype]:
            raise LanesimError(where, f"checkpoint expects '{key}' of shape {tuple(shape)} "
                               f"{dtype}, the env gives {tuple(have[key][0])} {have[key][1]}",
                               "use a scenario with the observation the model was trained on")
