"""``lanesim report``: rebuild a batch folder's summary and plots from episodes.csv.

Writes ``summary.csv`` (per scenario × agent: mean, std and 95 % CI of each
KPI) and the PNG plots again, then prints the summary — as a Markdown table
with ``--markdown``, ready for a README or a paper.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="rebuild summary.csv and plots of a batch folder",
                       description=__doc__)
    p.add_argument("folder", type=Path, help="a folder written by 'lanesim batch'")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.cli.batch import print_summary
    from lanesim.report import build_report
    from lanesim.runner import EpisodeLog, row_key

    keys = [row_key(r) for r in EpisodeLog(options.folder / "episodes.csv").rows()
            if r.get("episode", "").isdigit() and r.get("seed", "").isdigit()]
    repeated = len(keys) - len(set(keys))
    if repeated:
        sys.stderr.write(f"lanesim: warning: {options.folder / 'episodes.csv'} has {repeated} "
                         "row(s) repeating a (scenario, agent, seed, episode) key: those "
                         "episodes count more than once in the summary\n")
    report = build_report(options.folder)
    print_summary(report.summary, markdown=options.markdown)
    names = ", ".join(p.name for p in report.files)
    # The file list goes to stderr so `lanesim report DIR --markdown > table.md` is clean.
    sys.stderr.write(f"report: {report.folder} ({names})\n")
    return 0
