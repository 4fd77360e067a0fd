"""``lanesim batch``: run scenarios × agents × seeds from a spec, locally or on Ray.

Writes ``OUT/episodes.csv`` (a row per finished episode, flushed as it
finishes), ``summary.csv``, PNG plots and ``manifest.json``, and prints the
summary; with a baseline agent (the spec's ``baseline`` or ``--baseline``)
also ``paired.csv`` and the paired comparison with it. Rerunning the same
spec into the same folder resumes it; a different spec is refused unless
``--force``, and so is a folder whose rows were read from a scenario, network
or checkpoint file that has changed since (each file's sha256 is in the
manifest and is checked again before every episode: a file changed mid-run
stops the batch, the rows so far kept). Episodes that fail twice (one past its
time limit: once) are recorded with ``reason=error``, the batch goes on, and
the exit status is 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lanesim.cli.common import episode_timeout, positive_int
from lanesim.core.tables import format_table


def seed_list(text: str) -> list[int]:
    """'0,1,2', '0-9' (inclusive) or a mix like '0-4,10', within the spec's caps."""
    from lanesim.experiments.batch.spec import MAX_SEED, MAX_SEEDS

    seeds: list[int] = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        try:
            lo = int(first)
            hi = int(last) if dash else lo
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a seed list (write 0,1,2 or 0-9)") from None
        if lo < 0 or hi < lo:
            raise argparse.ArgumentTypeError(f"{part!r} is not a range of seeds >= 0")
        # Checked before the list is built: '0-1999999999' must not fill the memory first.
        if hi > MAX_SEED:
            raise argparse.ArgumentTypeError(f"{part!r}: seeds go up to {MAX_SEED}")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise argparse.ArgumentTypeError(f"{text!r} lists more than {MAX_SEEDS} seeds")
        seeds.extend(range(lo, hi + 1))
    return seeds


def add_parser(sub) -> None:
    p = sub.add_parser("batch", help="run a batch spec (scenarios × agents × seeds)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", type=Path, help="batch spec .toml")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local worker processes (default) or Ray")
    p.add_argument("--address", help="Ray cluster to join: 'auto' or ray://HOST:PORT "
                   "(default: start a local Ray)")
    p.add_argument("--workers", type=positive_int,
                   help="worker processes / Ray actors (default: one per CPU)")
    p.add_argument("--out", type=Path, help="output folder (overrides the spec's 'out')")
    p.add_argument("--force", action="store_true",
                   help="run into a folder whose manifest holds a different spec, or rows "
                   "read from scenario, network or checkpoint files that changed since "
                   "(mixes the two)")
    p.add_argument("--scenarios", nargs="+", metavar="SCENARIO",
                   help="override the spec's scenarios")
    p.add_argument("--agents", nargs="+", metavar="AGENT", help="override the spec's agents")
    p.add_argument("--seeds", type=seed_list, help="override the spec's seeds: 0,1,2 or 0-9")
    p.add_argument("--episodes", type=positive_int, help="override episodes per seed")
    p.add_argument("--baseline", metavar="AGENT",
                   help="override the spec's baseline: the agent the others are compared "
                   "with on the same seeds (paired.csv)")
    p.add_argument("--episode-timeout", type=episode_timeout, metavar="S",
                   help="kill an episode running longer than S seconds and record it as an "
                   "error (default: the spec's, else max(120, 20 × simulated seconds))")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.experiments.batch import resolve, run_batch

    spec = resolve(options.spec, scenarios=options.scenarios, agents=options.agents,
                   seeds=options.seeds, episodes=options.episodes, out=options.out,
                   episode_timeout_s=options.episode_timeout, baseline=options.baseline)
    result = run_batch(spec, backend=options.backend, workers=options.workers,
                       address=options.address, force=options.force,
                       progress=not options.quiet)
    print_summary(result.report.summary)
    if result.report.paired is not None:
        print_paired(result.report.paired)
    return finish(result)


def print_summary(summary, markdown: bool = False) -> None:
    """The summary table: plain text for terminals, Markdown for READMEs."""
    from lanesim.experiments.report import markdown_table, table_notes, table_rows

    rows, columns = table_rows(summary)
    print(markdown_table(rows, columns) if markdown else format_table(rows, columns))
    notes = table_notes(summary)
    print("\n".join(["", *(f"*{n}*" for n in notes)]) if markdown else "\n".join(notes))


def print_paired(paired, markdown: bool = False) -> None:
    """The paired comparison with the baseline, after the summary."""
    from lanesim.experiments.report import markdown_table
    from lanesim.experiments.report.paired import paired_notes, paired_table_rows

    rows, columns = paired_table_rows(paired)
    print()
    print(markdown_table(rows, columns) if markdown else format_table(rows, columns))
    notes = paired_notes(paired)
    print("\n".join(["", *(f"*{n}*" for n in notes)]) if markdown else "\n".join(notes))


def finish(result) -> int:
    """Say where the report is; name the failed episodes; the exit status."""
    from lanesim.experiments.batch.run import ERRORS_LOG, MAX_ATTEMPTS

    names = ", ".join(p.name for p in result.report.files)
    print(f"report: {result.out} ({names}, episodes.csv, manifest.json)")
    if not result.failures:
        return 0
    retried = sum(f.attempts >= MAX_ATTEMPTS for f in result.failures)
    once = len(result.failures) - retried
    said = [f"{n} episode{'s' if n > 1 else ''} {how}" for n, how in (
        (retried, f"failed {MAX_ATTEMPTS} times"),
        (once, f"failed once and {'were' if once > 1 else 'was'} not retried")) if n]
    sys.stderr.write(f"lanesim: {', '.join(said)} (rows with reason=error; details in "
                     f"{result.out / ERRORS_LOG}):\n")
    for failure in result.failures:
        sys.stderr.write(f"  {failure.line()}\n")
    return 1
