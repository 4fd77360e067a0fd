"""``lanesim run``: drive episodes of one scenario with one agent.

Appends one KPI row per episode to ``OUT/episodes.csv``, prints a short table,
and with ``--video`` writes the first episode's frames as ``OUT/episode0.mp4``.
Episodes whose rows are already in the folder are skipped, as a batch resumes;
the folder is locked while a run writes into it, and its ``manifest.json``
records the settings and the sha256 of the scenario, network and checkpoint
files the rows came from: a rerun with other settings or a changed file is
refused (use a new ``--out``), and a file that changes mid-run stops it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tqdm import tqdm

from lanesim.agents.registry import agent_forms
from lanesim.cli.common import display_problem, positive_int, seed_number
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
    p.add_argument("--seed", type=seed_number, default=0,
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
    from lanesim.core.atomic import check_output_folder
    from lanesim.experiments.batch.folder import locked_folder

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
    command = getattr(options, "command", None) or "run"
    # Held from the first look at the folder's rows to the last row: a second run or a
    # batch into the same folder stops with one line instead of adding the same episodes.
    # A run that fails before its first row leaves no folder it made.
    with locked_folder(options.out, command):
        rows, log_path = _run_locked(options, backend, command)
    if rows:
        print(format_table(rows, TABLE_COLUMNS))
    print(f"episodes: {log_path}")
    return 0


def _run_locked(options: argparse.Namespace, backend: str, command: str) -> tuple[list, Path]:
    from lanesim.agents.registry import agent_overrides, ego_driver_for, make_agent
    from lanesim.core.atomic import write_error
    from lanesim.env.episode import make_env, run_episodes
    from lanesim.experiments.batch.fingerprint import Inputs, checkpoint_file, scenario_files
    from lanesim.experiments.batch.run import stopped
    from lanesim.experiments.batch.single import CHANGED_HINT, RunFolder, run_settings
    from lanesim.observe.video import write_video

    folder = RunFolder(options.out, command)
    overrides = agent_overrides(options.agent)
    if options.safety:
        overrides.setdefault("ego", {})["safety"] = options.safety
    env = make_env(options.scenario, backend=backend, gui=options.gui,
                   ego_driver=ego_driver_for(options.agent), overrides=overrides)
    rows: list = []
    try:
        label = env.scenario.name
        checkpoint = checkpoint_file(options.agent)
        # Hashed before the policy loads its checkpoint; checked again after each episode.
        inputs = Inputs([*scenario_files(label, env.scenario),
                         *([checkpoint] if checkpoint else [])])
        policy = make_agent(options.agent, env.observation_space)
        folder.check(label, policy.name, run_settings(env.scenario), inputs)
        # As `lanesim batch` does: an episode whose row is already there is not run again.
        done = folder.log.done_keys()
        todo = [e for e in range(options.episodes)
                if (label, policy.name, options.seed, e) not in done]
        if len(todo) < options.episodes:
            print(f"skipping {options.episodes - len(todo)} episode(s) already in "
                  f"{folder.log.path} (scenario {label}, agent {policy.name}, seed "
                  f"{options.seed})")
        try:
            for episode in tqdm(todo, desc=f"{options.agent} episodes",
                                disable=options.quiet, unit="ep"):
                frames = [] if options.video and episode == todo[0] else None
                inputs.check(f"'lanesim {command}'", CHANGED_HINT)
                episode_rows = run_episodes(env, policy, options.seed, episode, frames)
                inputs.check(f"'lanesim {command}'", CHANGED_HINT)
                folder.append(episode_rows, options.seed, options.episodes)
                rows += episode_rows
                if frames:
                    video = options.out / f"episode{episode}.mp4"
                    try:
                        path = write_video(frames, video, options.video_fps)
                    except OSError as err:
                        raise write_error(video, err, "the episode's row is kept") from None
                    print(f"video: {path} ({len(frames)} frames, one per "
                          f"{env.scenario.episode.decision_interval_s:g} s decision, "
                          f"{options.video_fps} fps)")
        except LanesimError as err:
            refused = folder.close("failed", err)
            if folder.record is None:
                raise  # nothing was written: the plain error
            raise stopped(err, command, folder.log, refused) from None
        except Exception as err:
            folder.close("failed", LanesimError(command, f"{type(err).__name__}: {err}"))
            raise
        except BaseException:  # Ctrl-C, SIGTERM
            folder.close("interrupted")
            raise
        folder.close("complete")
    finally:
        env.close()
    return rows, folder.log.path
