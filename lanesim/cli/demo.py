"""``lanesim demo``: the job `make demo` runs — a small batch on the bundled roads.

Checks every bundled road network, then runs the bundled batch spec
(``lanesim/data/demo.toml``: ``highway3/dense`` and ``onramp/default`` × ``sumo``,
``keep_lane``, ``random``, ``dqn`` × five seeds, one-minute episodes) into
``runs/demo``, prints the summary table and says where the report (CSV files,
PNG plots, manifest) is. Run again, it resumes; if the bundled spec changed
since, a folder the demo made starts over (any other folder is refused).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lanesim.cli.common import positive_int
from lanesim.core.bundled import demo_spec_path


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="check the bundled roads and run the demo batch",
                       description=__doc__)
    p.add_argument("--out", type=Path, help="report folder (default: the spec's runs/demo)")
    p.add_argument("--workers", type=positive_int, help="worker processes (default: one per CPU)")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.cli.batch import finish, print_summary
    from lanesim.experiments.batch import resolve, run_batch
    from lanesim.sim.roads import bundled_names, bundled_net_path, check

    print("bundled road networks:")
    for name in bundled_names():
        summary = check(bundled_net_path(name))
        route = summary["routes"][0]
        print(f"  {name:16s} ok  {summary['edges']:2d} edges, longest route "
              f"{route['length_m'] / 1000:.1f} km, up to {route['max_lanes']} lanes")
    spec = resolve(demo_spec_path(), out=options.out)
    # A folder an older demo made starts over; anything else is refused as by `batch`.
    result = run_batch(spec, workers=options.workers, progress=not options.quiet,
                       purpose="demo")
    print_summary(result.report.summary)
    return finish(result)
