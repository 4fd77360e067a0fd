"""lanesim: SUMO traffic simulation for training and judging lane-change and speed policies.

Importing lanesim registers its Gymnasium environments (string entry points, so
they can be made inside spawned subprocesses; ``gymnasium.make_vec`` makes K egos
in one SUMO through the ``vector_entry_point``) and imports neither torch nor
libsumo; SUMO starts when an environment is reset.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("lanesim")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+source"

ENV_IDS = {
    "lanesim/Highway-v0": "highway3/dense",
    "lanesim/HighwayCurved-v0": "highway4_curved/default",
    "lanesim/OnRamp-v0": "onramp/default",
    "lanesim/LaneDrop-v0": "lanedrop/default",
}


def register_envs() -> None:
    """Register the lanesim envs with Gymnasium; safe to call more than once."""
    import gymnasium

    for env_id, scenario in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="lanesim.env:LanesimEnv",
                               vector_entry_point="lanesim.env.vector:LanesimVectorEnv",
                               kwargs={"scenario": scenario}, disable_env_checker=False)


register_envs()
