"""Batch throughput: episodes per second with 1 and 2 workers, local and Ray.

Runs the same small batch (one scenario, one agent, N seeds, one episode each;
60-second episodes by default, with the scenario's own observations) through
``run_batch`` on each backend and worker count, each into a fresh temporary
folder, and prints one table:

- ``wall s``: the whole call (checks, worker start-up or ``ray.init``, episodes);
- ``run s``: first task sent → last row written;
- ``ep/s``: steady-state episodes per second, counted from the moment every
  worker has delivered its first episode (which also pays for its start-up);
- ``scaling``: ep/s ÷ the same backend's 1-worker ep/s;
- ``episode s``: median time a worker spent on one episode (env reset included;
  the first episode of each worker is left out of this and the next two);
- ``dispatch ms``: median per-episode overhead = driver round trip − worker time
  (pipes for local; scheduling, serialisation and transfer for Ray), and
  ``overhead %`` = dispatch ÷ episode.

Run: ``.venv/bin/python benchmarks/bench_batch.py [--episodes 16] [--duration-s 60]``.
The numbers depend on what else the machine is doing; say so when you quote them.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
from pathlib import Path

from lanesim.experiments.batch import resolve, run_batch


def get_options(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="highway3/dense")
    p.add_argument("--agent", default="sumo")
    p.add_argument("--episodes", type=int, default=16,
                   help="episodes per configuration (more than the largest worker count)")
    p.add_argument("--duration-s", type=float, default=60.0, help="episode length (sim s)")
    p.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    p.add_argument("--backends", default="local,ray", help="backends, comma-separated")
    return p.parse_args(argv)


def measure(options, backend: str, workers: int, root: Path) -> dict:
    table = {"scenarios": [options.scenario], "agents": [options.agent],
             "seeds": list(range(options.episodes)), "episodes": 1,
             "overrides": {"episode": {"duration_s": options.duration_s}}}
    spec = resolve(None, table, out=root / f"{backend}-{workers}")
    result = run_batch(spec, backend=backend, workers=workers, progress=False,
                       say=lambda _line: None)
    assert not result.failures, [f.line() for f in result.failures]
    # Each worker's first episode also pays for its start (imports, actor creation):
    # the steady state is measured from the moment every worker has delivered one.
    warm = result.timings[workers:]
    arrivals = [t[3] for t in result.timings]
    steady_s = arrivals[-1] - arrivals[workers - 1]
    return {"backend": backend, "workers": workers, "episodes": result.ran,
            "wall_s": result.wall_s, "run_s": result.run_s,
            "eps": len(warm) / steady_s,
            "episode_s": statistics.median(t[1] for t in warm),
            "dispatch_ms": 1000 * statistics.median(t[0] - t[1] for t in warm)}


def main(options: argparse.Namespace) -> int:
    backends = options.backends.split(",")
    counts = [int(w) for w in options.workers.split(",")]
    rows = []
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        for backend in backends:
            for workers in counts:
                rows.append(measure(options, backend, workers, Path(tmp)))
                print(f"  done: {backend} × {workers}", flush=True)
    base = {r["backend"]: r["eps"] for r in rows if r["workers"] == counts[0]}
    print(f"\nbatch throughput: {options.scenario}, agent {options.agent}, "
          f"{options.episodes} episodes of {options.duration_s:g} s each; "
          f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}; 1-minute load average {load_before:.1f} "
          f"before, {os.getloadavg()[0]:.1f} after (other work on the machine shows here)")
    header = (f"{'backend':8s} {'workers':>7s} {'wall s':>7s} {'run s':>7s} {'ep/s':>6s} "
              f"{'scaling':>7s} {'episode s':>9s} {'dispatch ms':>11s} {'overhead %':>10s}")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['backend']:8s} {r['workers']:7d} {r['wall_s']:7.1f} {r['run_s']:7.1f} "
              f"{r['eps']:6.2f} {r['eps'] / base[r['backend']]:6.2f}x {r['episode_s']:9.2f} "
              f"{r['dispatch_ms']:11.1f} {100 * r['dispatch_ms'] / 1000 / r['episode_s']:9.2f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(get_options()))
