"""``lanesim report``: rebuild a batch folder's summary and plots from episodes.csv.

Writes ``summary.csv`` (per scenario × agent: mean, std and 95 % CI of each
KPI) and the PNG plots again, then prints the summary — as a Markdown table
with ``--markdown``, ready for a README or a paper. With ``--baseline AGENT``
it also writes ``paired.csv`` and prints each agent against that one on the
same seeds: the mean per-seed ratio and difference with paired 95 % CIs, and
the collision-episode rate with its Wilson interval.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="rebuild summary.csv and plots of a batch folder",
                       description=__doc__)
    p.add_argument("folder", type=Path, help="a folder written by 'lanesim batch'")
    p.add_argument("--markdown", action="store_true", help="print Markdown tables")
    p.add_argument("--baseline", metavar="AGENT",
                   help="compare every agent with this one on the same seeds (paired.csv)")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.cli.batch import print_paired, print_summary
    from lanesim.env.episode import row_key
    from lanesim.experiments.episode_log import EpisodeLog
    from lanesim.experiments.report import build_report

    # Every row is checked as it is read: a short or malformed one is refused at its line.
    # The egos of a group episode share its key; each ego's row is its own.
    keys = [(*row_key(r), int(r.get("ego") or 0))
            for r in EpisodeLog(options.folder / "episodes.csv").rows()]
    repeated = len(keys) - len(set(keys))
    if repeated:
        sys.stderr.write(f"lanesim: warning: {options.folder / 'episodes.csv'} has {repeated} "
                         "row(s) repeating a (scenario, agent, seed, episode, ego) key: those "
                         "episodes count more than once in the summary\n")
    report = build_report(options.folder, baseline=options.baseline)
    print_summary(report.summary, markdown=options.markdown)
    if report.paired is not None:
        print_paired(report.paired, markdown=options.markdown)
    names = ", ".join(p.name for p in report.files)
    # The file list goes to stderr so `lanesim report DIR --markdown > table.md` is clean.
    sys.stderr.write(f"report: {report.folder} ({names})\n")
    return 0
