"""``lanesim run``: drive episodes of one scenario with one agent.

Appends one KPI row per episode to ``OUT/episodes.csv``, prints a short table,
and with ``--video`` writes the first episode's frames as ``OUT/episode0.mp4``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tqdm import tqdm

from lanesim.agents.registry import agent_forms
from lanesim.cli.common import display_problem, non_negative_int, positive_int
from lanesim.core.errors import LanesimError
from lanesim.core.tables import format_table

TABLE_COLUMNS = ["agent", "seed", "episode", "ego", "avg_speed_kmh", "distance_m", "overtakes",
                 "overtaken_by", "lane_changes", "collisions", "reason"]


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run episodes of a scenario with one agent",
                       description=__doc__)
    p.add_argument("scenario", help="bundled name (highway3/dense) or a scenario .toml")
    p.add_argument("--agent", default="sumo", help=f"one of {agent_forms()} (dqn alone: the "
                   "bundled model)")
    p.add_argument("--episodes", type=positive_int, default=1, help="episodes to drive")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="first seed; episode k of seed s runs SUMO seed s*1000+k")
    p.add_argument("--out", type=Path, default=Path("runs/run"),
                   help="folder for episodes.csv (rows already there are skipped) and videos")
    p.add_argument("--video", action="store_true", help="write the first episode as MP4")
    p.add_argument("--video-fps", type=positive_int, default=8,
                   help="frames per second of the video (one frame per decision)")
    p.add_argument("--safety", choices=("sumo", "none"), help="override ego.safety")
    p.add_argument("--backend", choices=("auto", "libsumo", "traci"),
                   help="SUMO connection (default: auto = libsumo, or traci with --gui)")
    p.add_argument("--gui", action="store_true",
                   help="watch in sumo-gui (needs a display; uses the TraCI backend)")
    p.set_defaults(func=main)


def main(options: argparse.Namespace) -> int:
    from lanesim.agents.registry import agent_overrides, ego_driver_for, make_agent
    from lanesim.core.atomic import check_output_folder, make_output_folder
    from lanesim.env.episode import make_env, run_episodes
    from lanesim.experiments.episode_log import EpisodeLog
    from lanesim.observe.video import write_video

    backend = options.backend or "auto"
    if options.gui:
        if backend == "libsumo":
            raise LanesimError("--gui", "sumo-gui runs over TraCI, not libsumo",
                               "drop --backend libsumo")
        problem = display_problem()
        if problem:
            raise LanesimError("--gui", problem, "run without --gui, or write a --video")
    if options.episodes > 1000:
        raise LanesimError("--episodes", "at most 1000 episodes per seed", "use more seeds")
    check_output_folder(options.out)
    overrides = agent_overrides(options.agent)
    if options.safety:
        overrides.setdefault("ego", {})["safety"] = options.safety
    env = make_env(options.scenario, backend=backend, gui=options.gui,
                   ego_driver=ego_driver_for(options.agent), overrides=overrides)
    try:
        policy = make_agent(options.agent, env.observation_space)
        log = EpisodeLog(options.out / "episodes.csv")
        # As `lanesim batch` does: an episode whose row is already there is not run again.
        done = log.done_keys()
        label = env.scenario.name
        todo = [e for e in range(options.episodes)
                if (label, policy.name, options.seed, e) not in done]
        if len(todo) < options.episodes:
            print(f"skipping {options.episodes - len(todo)} episode(s) already in {log.path} "
                  f"(scenario {label}, agent {policy.name}, seed {options.seed})")
        rows = []
        for episode in tqdm(todo, desc=f"{options.agent} episodes",
                            disable=options.quiet, unit="ep"):
            frames = [] if options.video and episode == todo[0] else None
            episode_rows = run_episodes(env, policy, options.seed, episode, frames)
            # Made once an episode has finished: a scenario that cannot start leaves no folder.
            make_output_folder(options.out)
            log.append(episode_rows)
            rows += episode_rows
            if frames:
                path = write_video(frames, options.out / f"episode{episode}.mp4",
                                   options.video_fps)
                print(f"video: {path} ({len(frames)} frames, one per "
                      f"{env.scenario.episode.decision_interval_s:g} s decision, "
                      f"{options.video_fps} fps)")
    finally:
        env.close()
    if rows:
        print(format_table(rows, TABLE_COLUMNS))
    print(f"episodes: {log.path}")
    return 0
