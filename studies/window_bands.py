"""Where around an ego does the traffic window change the traffic? Spread egos with a
window each against the same egos on the whole road, on the same seeds.

At every decision each ego's surroundings are counted in bands along the route behind
and ahead of it: SUMO's vehicles and, with the window, its ghosts (the vehicles it
keeps outside SUMO). The table is the window's mean count ÷ the whole road's, per band
and per 30 s of the episode, pooled over the egos and seeds. The egos are driven by
SUMO (``--driver``), so both runs start from the same state and differ by the window
alone; the intervals are not computed (use ``studies/fidelity.py`` for the verdict).

Run: ``.venv/bin/python studies/window_bands.py --seeds 12 [--egos 4 --driver keep_lane]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from lanesim.env.multi import ManyEgos

BANDS_M = ((-900, -600), (-600, -300), (-300, -100), (-100, 0), (0, 100), (100, 300),
           (300, 600))
BIN_S = 30.0
DRIVERS = {"sumo": "sumo", "keep_lane": "sumo_keep_lane"}


def route_positions(egos: ManyEgos) -> np.ndarray:
    """Every background vehicle's place along the route, SUMO's and the window's ghosts."""
    api = egos._sim.api
    s = [egos.coords.s(api.vehicle.getRoadID(v), api.vehicle.getLanePosition(v))
         for v in api.vehicle.getIDList() if v not in egos.episodes]
    s = np.array([np.nan if x is None else x for x in s])
    if egos.window is not None and len(egos.window._ghosts):
        s = np.concatenate([s, egos.window._locate_ghosts()[0]])
    return s


def band_counts(scenario: str, count: int, spacing_m: float, seeds: list[int],
                driver: str, window: bool, bins: int) -> np.ndarray:
    """Mean vehicles per (time bin, band) around each ego, over egos and seeds."""
    overrides = {"egos": {"count": count, "placement": "spread", "spacing_m": spacing_m}}
    if not window:
        overrides["traffic"] = {"window": {"behind_m": 0.0, "ahead_m": 0.0}}
    egos = ManyEgos(scenario, overrides=overrides, ego_driver=DRIVERS[driver])
    totals, samples = np.zeros((bins, len(BANDS_M))), np.zeros((bins, 1))
    try:
        for seed in seeds:
            egos.reset(seed=seed)
            start_s = egos._sim.time_s
            while egos.live:
                results = egos.step({ego: 1 for ego in egos.live})
                k = min(int((egos._sim.time_s - start_s) // BIN_S), bins - 1)
                s = route_positions(egos)
                for ego in egos.live:
                    state = egos.episodes[ego].ego
                    at = egos.coords.s(state.road_id, state.lane_pos_m) if state else None
                    if at is None:
                        continue
                    d = s - at
                    totals[k] += [np.count_nonzero((d >= lo) & (d < hi)) for lo, hi in BANDS_M]
                    samples[k] += 1
                for ego, (_, _, terminated, truncated, _) in results.items():
                    if terminated or truncated:
                        egos.park(ego)
    finally:
        egos.close()
    return totals / np.maximum(samples, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="highway3/dense")
    parser.add_argument("--egos", type=int, default=4)
    parser.add_argument("--seeds", type=int, default=12, help="group episodes")
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--driver", choices=sorted(DRIVERS), default="keep_lane")
    args = parser.parse_args()
    probe = ManyEgos(args.scenario, count=args.egos, placement="spread")
    spacing, duration = probe.spacing_m, probe.scenario.episode.duration_s
    probe.close()
    bins = int(np.ceil(duration / BIN_S))
    seeds = [args.first_seed + args.egos * i for i in range(args.seeds)]
    counts = {window: band_counts(args.scenario, args.egos, spacing, seeds, args.driver,
                                  window, bins) for window in (True, False)}
    print(f"{args.scenario}: {args.egos} spread egos {spacing:g} m apart, {args.driver}, "
          f"{len(seeds)} group episodes (seeds {seeds[0]}, {seeds[1] if len(seeds) > 1 else ''}"
          f" …); window ÷ whole road, vehicles in each band along the route")
    print("time s     " + "".join(f"{f'{lo}..{hi} m':>13}" for lo, hi in BANDS_M))
    for k in range(bins):
        ratio = counts[True][k] / counts[False][k]
        print(f"{k * BIN_S:4.0f}-{(k + 1) * BIN_S:<4.0f} " + "".join(f"{r:13.3f}" for r in ratio))
    print("whole road, vehicles per band (mean over the episode): " + ", ".join(
        f"{x:.1f}" for x in counts[False].mean(axis=0)))


if __name__ == "__main__":
    main()
