"""``lanesim warm``: build the warmed-up states that episodes start from, ahead of time.

A scenario with ``[episode] reset = "warm_state"`` starts each episode from a
saved SUMO state after its warm-up (``lanesim.sim.warm_states``). Those states are made
on first use; this command makes them before a batch or a training run, so the
first episodes cost no more than the rest. With ``--seeds`` (and ``--episodes``,
as in ``lanesim batch``) only the states those episodes use are built;
without, the scenario's whole pool.
"""

from __future__ import annotations

import argparse
import time

from lanesim.cli.batch import seed_list
from lanesim.cli.common import positive_int
from lanesim.core.errors import LanesimError
from lanesim.core.tables import format_table


def add_parser(sub) -> None:
    p = sub.add_parser("warm", help="build the warmed-up states of scenarios ahead of time",
                       description=__doc__,
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="bundled name (highway3/dense) or a scenario .toml")
    p.add_argument("--seeds", type=seed_list, help="only what these seeds use: 0,1,2 or 0-9")
    p.add_argument("--episodes", type=positive_int, default=1,
                   help="episodes per seed (with --seeds)")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.core.seeds import episode_seed
    from lanesim.env.episode import make_env
    from lanesim.sim.warm_states import cache_root

    sumo_seeds = None
    if options.seeds is not None:
        sumo_seeds = [episode_seed(s, e) for s in options.seeds
                      for e in range(options.episodes)]
    rows = []
    for name in options.scenarios:
        env = make_env(name, overrides={"observation": {"image": False, "sensor": False}})
        try:
            if env.scenario.reset_mode != "warm_state":
                raise LanesimError(name, "this scenario simulates its warm-up at every reset",
                                   "set [episode] reset = \"warm_state\" to use saved states")
            t0 = time.perf_counter()
            needed, built = env.warm(sumo_seeds)
            rows.append({"scenario": name, "states": needed, "built now": built,
                         "seconds": f"{time.perf_counter() - t0:.1f}"})
        finally:
            env.close()
    print(format_table(rows, ["scenario", "states", "built now", "seconds"]))
    print(f"cache: {cache_root() / 'warm_states'}")
    return 0
