"""The fidelity guard: do the fast simulation settings leave the ego's traffic unchanged?

Runs the two SUMO-driven baselines (``sumo``: SUMO's own driver; ``keep_lane``)
on the same seeds under the reference settings (``[episode] reference = true``:
0.1 s steps, the whole road, a simulated warm-up, one ego) and under each candidate
setting (by default the scenario as shipped; more with ``--config``), then
compares them seed by seed (paired): mean ego speed within ±3 %, overtakes
within ±10 %, lane changes per km within ±15 % (``sumo`` only: ``keep_lane``
changes lanes only when forced), mean vehicles within 100 m of the ego within
±5 %, and each lane's share of the trucks within 100 m within ±5 points. A
criterion passes when its point estimate is inside the tolerance; its paired
95 % Student-t interval is printed beside it, flagged "not resolved at this n"
when it is wider than the tolerance (unless it lies wholly beyond it). Per-episode
rows go to ``runs/fidelity/<scenario>-<config>.csv`` (``--rescore`` prints the
tables from them again); the exit status is 0 when every criterion of every
candidate passes.

A candidate whose ``[egos] count`` is K > 1 (``placement = "spread"``; e.g.
``--config 'egos4={"egos":{"count":4,"placement":"spread"}}'``) runs K spread egos in
one SUMO (:class:`~lanesim.env.multi.ManyEgos`, the whole road) on every K-th seed, and
each ego's episode is one candidate episode, measured around that ego: ego k of the
group on seed s pairs with the reference episode on seed s + k, so ``--seeds`` (a
multiple of K) counts the pairs and one reference run serves every candidate
(:mod:`lanesim.experiments.fidelity.compare` says why, and how the interval treats
the egos of one group).

``--against shipped`` also prints each other candidate against ``shipped`` (the
same seeds, the same warmed-up starting states), which isolates what that
candidate adds on top of the shipped settings with much narrower intervals;
those tables inform, the verdict is always against the reference.
``--rescore --rows-from DIR`` pools the rows of runs on other seeds (written to
DIR by the same command with another ``--first-seed``) with those in ``--out``.
Run: ``.venv/bin/python studies/fidelity.py [--scenario highway3/dense] [--seeds 40]
[--config 'step0.25={"episode":{"step_length_s":0.25}}'] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing
import re
import time
from pathlib import Path

from lanesim.core.errors import LanesimError
from lanesim.core.scenario import load_scenario, merge_overrides
from lanesim.experiments.fidelity.compare import (
    compare,
    egos_per_episode,
    group_seeds,
    pair_seed,
    table,
)
from lanesim.experiments.fidelity.episodes import DRIVERS, init_worker, run_task

#: The reference: 0.1 s steps, the whole road, the warm-up simulated, one ego.
REFERENCE = {"episode": {"reference": True}, "egos": {"count": 1}}
#: The observation does not steer a SUMO-driven ego; skipping the image saves time.
BASE_OVERRIDES = {"observation": {"image": False}}


def write_rows(rows: list[dict], path: Path) -> None:
    columns = list(dict.fromkeys(c for r in rows for c in r))  # every column any row has
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(sorted(rows, key=lambda r: (r["agent"], int(r["seed"]),
                                                     int(r.get("ego") or 0))))


def _config(text: str) -> tuple[str, dict]:
    name, sep, spec = text.partition("=")
    if not sep or not re.fullmatch(r"[A-Za-z0-9._-]+", name):
        raise argparse.ArgumentTypeError(f"{text!r}: write NAME=JSON, NAME of letters, "
                                         "digits, '.', '_' or '-'")
    try:
        overrides = json.loads(spec)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{name}: not JSON: {err}") from None
    if not isinstance(overrides, dict) or not all(isinstance(v, dict) for v in overrides.values()):
        raise argparse.ArgumentTypeError(f"{name}: give {{section: {{key: value}}}}")
    return name, overrides


def get_options(args: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="highway3/dense")
    parser.add_argument("--seeds", type=int, default=40, help="paired episodes per driver "
                        "and config (a multiple of a K-ego candidate's K: its ego-episodes)")
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--config", type=_config, action="append", default=[],
                        metavar="NAME=JSON", help="a candidate setting besides 'shipped'; "
                        "with [egos] count K > 1, K spread egos in one SUMO")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--duration", type=float, default=None,
                        help="episode.duration_s for every config (default: the scenario's)")
    parser.add_argument("--out", type=Path, default=Path("runs/fidelity"))
    parser.add_argument("--reuse", action="append", default=[], metavar="NAME",
                        help="read this config's rows from an earlier run's CSV instead of "
                        "running it again (e.g. the slow reference)")
    parser.add_argument("--rescore", action="store_true", help="run nothing: print the "
                        "tables from the CSVs the same command wrote before")
    parser.add_argument("--rows-from", action="append", default=[], type=Path, metavar="DIR",
                        help="with --rescore: also read the rows of a run on other seeds "
                        "written to DIR (give --first-seed/--seeds spanning all of them)")
    parser.add_argument("--against", metavar="NAME", default=None,
                        help="also compare every other candidate with this one (e.g. "
                        "shipped): informative, not part of the verdict")
    options = parser.parse_args(args)
    if options.rows_from and not options.rescore:
        parser.error("--rows-from goes with --rescore")
    return options


def egos_of(scenario: str, configs: dict[str, dict], seeds: list[int]) -> dict[str, int]:
    """Each config's egos per episode, read from its scenario; a :class:`LanesimError`
    for a config the guard cannot pair (egos not spread, seeds not a multiple)."""
    egos = {}
    for name, overrides in configs.items():
        sc = load_scenario(scenario, overrides)
        if sc.egos.count > 1 and sc.egos.placement != "spread":
            raise LanesimError(name, f"[egos] placement = {sc.egos.placement!r}: the guard "
                               "compares spread egos, each an episode of its own",
                               "set egos.placement = 'spread'; together egos interact")
        if len(seeds) % sc.egos.count:
            raise LanesimError(name, f"--seeds {len(seeds)} is not a multiple of its "
                               f"{sc.egos.count} egos", "ego k of the group on seed s "
                               "pairs with the reference on seed s + k")
        egos[name] = sc.egos.count
    return egos


def main(options: argparse.Namespace) -> int:
    seeds = list(range(options.first_seed, options.first_seed + options.seeds))
    common = merge_overrides(BASE_OVERRIDES, {"episode": {"duration_s": options.duration}}
                   if options.duration else {})
    configs = {"reference": REFERENCE, "shipped": {}, **dict(options.config)}
    results: dict[str, list[dict]] = {}
    speed: dict[str, str] = {}
    csv_path = {name: options.out / f"{options.scenario.replace('/', '_')}-{name}.csv"
                for name in configs}
    if options.against is not None and options.against not in configs:
        print(f"--against {options.against}: not one of {', '.join(configs)}")
        return 2
    if options.rescore:
        for name, path in csv_path.items():
            results[name] = []
            for folder in [options.out, *options.rows_from]:
                with (folder / path.name).open(newline="") as f:
                    results[name] += list(csv.DictReader(f))
            speed[name] = "rows from " + ", ".join(
                str(folder / path.name) for folder in [options.out, *options.rows_from])
        return report(options.scenario, seeds, results, speed, options.against)
    overrides = {name: merge_overrides(common, o) for name, o in configs.items()}
    try:
        egos = egos_of(options.scenario, overrides, seeds)
    except LanesimError as err:
        print(f"lanesim: error: {err}")
        return 2
    with multiprocessing.get_context("spawn").Pool(options.workers, init_worker) as pool:
        for name in configs:
            if name in options.reuse:  # rows of an earlier run with the same seeds
                with csv_path[name].open(newline="") as f:
                    results[name] = list(csv.DictReader(f))
                if sorted({pair_seed(r) for r in results[name]}) != seeds:
                    print(f"{name}: {csv_path[name]} holds other seeds; run it again")
                    return 2
                speed[name] = f"rows from {csv_path[name]}"
                continue
            tasks = [(name, options.scenario, overrides[name], agent, seed, egos[name])
                     for agent in DRIVERS for seed in group_seeds(seeds, egos[name])]
            start = time.perf_counter()
            results[name] = rows = [row for task_rows in pool.imap_unordered(run_task, tasks)
                                    for row in task_rows]
            wall_s = time.perf_counter() - start
            write_rows(rows, csv_path[name])
            ok = [r for r in rows if r["reason"] != "error"]
            used = ok[0] if ok else {}
            episodes = f"{len(tasks)} episodes" + (
                f" of {egos[name]} egos" if egos[name] > 1 else "")
            speed[name] = (f"{wall_s:.0f} s wall for {episodes} "
                           f"({len(rows) - len(ok)} ego-episodes failed), "
                           f"{sum(int(r['steps']) for r in ok) / wall_s:.0f} decisions/s")
            print(f"{name}: {json.dumps(configs[name])} → step {used.get('step_length_s')} s, "
                  f"{used.get('reset_mode')}, {used.get('window')}; {speed[name]} with "
                  f"{options.workers} workers", flush=True)
    return report(options.scenario, seeds, results, speed, options.against)


def pairs_line(seeds: list[int], rows: list[dict]) -> str:
    """What the pairs of a candidate are, for a table's heading."""
    egos = egos_per_episode(rows)
    span = f"({seeds[0]}..{seeds[-1]})"
    if egos == 1:
        return f"{len(seeds)} paired seeds {span}"
    on = ", ".join(str(s) for s in group_seeds(seeds, egos)[:2])
    episodes = len(seeds) // egos
    return (f"{len(seeds)} paired ego-episodes {span}: {episodes} "
            f"episode{'s' if episodes > 1 else ''} of "
            f"{egos} spread egos (seeds {on}{', …' if len(seeds) > 2 * egos else ''}), "
            "ego k paired with seed + k; the interval counts each episode's egos as one group")


def report(scenario: str, seeds: list[int], results: dict[str, list[dict]],
           speed: dict[str, str], against: str | None = None) -> int:
    """Print each candidate's table against the reference (and, with ``against``,
    against that candidate too); 0 when everything passes against the reference."""
    everything_passes = True
    for name in list(results)[1:]:
        text, ok = table(compare(results["reference"], results[name], seeds))
        failed = any(r["reason"] == "error" for r in results[name] + results["reference"])
        everything_passes &= ok and not failed
        print(f"\n{scenario}: {name} vs reference, {pairs_line(seeds, results[name])}; "
              f"{name}: {speed[name]}; reference: "
              f"{speed['reference']}{'; episodes FAILED' if failed else ''}")
        print(text)
    for name in list(results)[1:] if against else []:
        if name == against:
            continue
        text, _ = table(compare(results[against], results[name], seeds), against, verdict=False)
        print(f"\n{scenario}: {name} vs {against} — what {name} adds on top of {against}, "
              f"{pairs_line(seeds, results[name])}; informative: the verdict above is "
              f"against the reference")
        print(text)
    return 0 if everything_passes else 1
