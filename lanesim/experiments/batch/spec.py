"""Batch specs: which scenarios, agents, seeds and episodes a batch runs.

A spec is a TOML file, validated like a scenario (unknown keys and bad values
name the file and the key)::

    scenarios = ["highway3/dense", "onramp/default"]   # bundled names or .toml paths
    agents = ["sumo", "keep_lane", "random"]           # also dqn:CKPT, python:MOD:FACTORY
    seeds = [0, 1, 2]                                  # or { start = 0, count = 10 }
    episodes = 1                                       # per seed
    out = "runs/demo"                                  # relative to the working folder
    baseline = "sumo"                                  # optional: paired.csv against it

    [overrides]                                        # merged into every scenario
    episode = { duration_s = 60 }

    [[scenarios]]  # (instead of the list above) entries with their own overrides
    name = "highway3/dense"
    label = "dense-600"                                # what the rows call it
    overrides = { traffic = { density_veh_h_lane = 600 } }

Scenario paths are relative to the spec file. A scenario entry with overrides
and no label is labelled ``name[section.key=value,...]``. Resolving a spec
loads every scenario with its overrides and checks every agent, so a mistake
surfaces before any output is written. The resolved spec's *identity* (labels,
resolved scenario configs, agents, seeds, episodes) is what a batch folder's
manifest must match to be resumed; the ``baseline`` only changes the report,
so it is not part of it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lanesim.core import config
from lanesim.core.config import option
from lanesim.core.errors import LanesimError
from lanesim.core.seeds import MAX_EPISODES_PER_SEED

#: Seeds above this would overflow SUMO's 32-bit seed once episodes are folded in.
MAX_SEED = 2_000_000
#: Seeds one batch may list, however they are written (a list, a range, --seeds A-B).
MAX_SEEDS = 100_000
#: The longest time limit an episode may be given: ten days, above the longest default
#: (20 × (36,000 s + 3,600 s) = 792,000 s); the OS's wait timers overflow at ~24 days.
MAX_EPISODE_TIMEOUT_S = 864_000.0


@dataclass(frozen=True)
class ScenarioEntry:
    name: str = option(doc="a bundled scenario ('highway3/dense') or a scenario .toml")
    label: str = option("", doc="what the rows call this entry (default: the name, plus "
                        "its overrides)")


@dataclass(frozen=True, kw_only=True)
class SeedRange:
    start: int = option(0, doc="first seed", min=0, max=MAX_SEED)
    count: int = option(doc="how many consecutive seeds", min=1, max=MAX_SEEDS)


@dataclass(frozen=True, kw_only=True)
class SpecFile:
    scenarios: tuple[ScenarioEntry, ...] = option(doc="scenarios to run")
    agents: tuple[str, ...] = option(doc="agent specs: sumo, keep_lane, random, dqn[:CKPT], "
                                     "python:MODULE:FACTORY")
    seeds: tuple[int, ...] = option(doc="a list of seeds, or { start = 0, count = N }")
    episodes: int = option(1, doc="episodes per seed", min=1, max=MAX_EPISODES_PER_SEED)
    out: str = option("", doc="output folder (default: runs/<spec name>)")
    episode_timeout_s: float = option(
        0.0, doc="an episode running longer is killed with its worker and recorded as an "
        "error (0: max(120 s, 20 × the episode's simulated time))", min=0.0,
        max=MAX_EPISODE_TIMEOUT_S)
    baseline: str = option("", doc="one of the agents: the report compares every agent "
                           "with it on the same seeds (paired.csv); empty: no comparison")


@dataclass(frozen=True)
class ResolvedScenario:
    """One scenario entry, loaded: ``ref`` is what a worker passes to ``LanesimEnv``."""

    label: str
    name: str
    ref: str
    overrides: dict
    config: dict


@dataclass(frozen=True)
class Task:
    """One episode to run; everything a worker needs, and picklable."""

    label: str
    scenario: str
    overrides: dict
    agent: str
    ego_driver: str
    seed: int
    episode: int
    #: Wall-clock seconds the episode may take in its worker (set-up included).
    timeout_s: float = math.inf

    @property
    def key(self) -> tuple[str, str, int, int]:
        return (self.label, self.agent, self.seed, self.episode)

    @property
    def env_key(self) -> tuple[str, str, str]:
        return (self.scenario, json.dumps(self.overrides, sort_keys=True), self.ego_driver)


@dataclass(frozen=True)
class BatchSpec:
    source: Path | None
    scenarios: tuple[ResolvedScenario, ...]
    agents: tuple[str, ...]
    ego_drivers: dict
    #: Scenario overrides an agent needs (a DQN: the observation it was trained on).
    agent_overrides: dict
    seeds: tuple[int, ...]
    episodes: int
    out: Path
    #: From the spec or --episode-timeout; None: :func:`default_timeout_s` per scenario.
    episode_timeout_s: float | None = None
    #: sha256 of each ``dqn:PATH`` agent's checkpoint: a changed file is another agent.
    agent_files: dict | None = None
    #: The agent the report pairs the others with; "" for none (not in the identity).
    baseline: str = ""

    def timeout_s(self, scenario: ResolvedScenario) -> float:
        return self.episode_timeout_s or default_timeout_s(scenario.config)

    def env_overrides(self, scenario: ResolvedScenario, agent: str) -> dict:
        """The scenario's overrides with the agent's on top (they must hold for it)."""
        merged = {section: dict(values) for section, values in scenario.overrides.items()}
        for section, values in self.agent_overrides[agent].items():
            merged.setdefault(section, {}).update(values)
        return merged

    def tasks(self) -> list[Task]:
        """Every episode, grouped by scenario and agent so workers reuse their env."""
        return [Task(sc.label, sc.ref, self.env_overrides(sc, agent), agent,
                     self.ego_drivers[agent], seed, ep, self.timeout_s(sc))
                for sc in self.scenarios for agent in self.agents
                for seed in self.seeds for ep in range(self.episodes)]

    def identity(self) -> dict[str, Any]:
        """What decides the rows; JSON-normalised so it compares with a stored manifest."""
        identity = {
            "scenarios": [{"label": s.label, "name": s.name, "overrides": s.overrides,
                           "config": s.config} for s in self.scenarios],
            "agents": list(self.agents), "seeds": list(self.seeds), "episodes": self.episodes,
            "agent_overrides": {a: o for a, o in self.agent_overrides.items() if o},
        }
        if self.agent_files:  # only then: folders of batches without one still resume
            identity["agent_files"] = self.agent_files
        return json.loads(json.dumps(identity))


def default_timeout_s(config: dict) -> float:
    """Generous: max(120 s, 20 × the simulated warm-up and episode), as the issue asks;
    a normal episode runs far faster than real time, a stuck one never ends."""
    simulated_s = config["episode"]["duration_s"] + config["traffic"]["warmup_s"]
    return max(120.0, 20.0 * simulated_s)


def checkpoint_hashes(agents: tuple[str, ...]) -> dict[str, str]:
    """sha256 of the checkpoint file of each ``dqn:PATH`` / ``dqn_nolayer:PATH`` agent
    (part of the identity; the bundled models' files are fingerprinted with the other
    inputs in the manifest)."""
    from lanesim.agents.registry import PATH_AGENTS, parse_spec
    from lanesim.experiments.batch.fingerprint import checkpoint_file
    from lanesim.sim.roads import sha256_file

    hashes = {}
    for agent in agents:
        name, arg = parse_spec(agent)
        checkpoint = checkpoint_file(agent) if name in PATH_AGENTS and arg else None
        if checkpoint is not None and checkpoint.path.is_file():
            hashes[agent] = sha256_file(checkpoint.path)
    return hashes


def parse_table(table: dict, where: str) -> tuple[SpecFile, dict, list[dict]]:
    """(spec, global overrides, per-scenario overrides) from a spec's TOML table."""
    table = dict(table)
    overrides = _overrides(table.pop("overrides", {}), where, "overrides")
    entry_overrides = []
    scenarios = table.get("scenarios")
    if isinstance(scenarios, list):
        normalised = []
        for i, item in enumerate(scenarios):
            if isinstance(item, str):
                item = {"name": item}
            elif isinstance(item, dict):
                item = dict(item)
                entry_overrides.append(_overrides(item.pop("overrides", {}), where,
                                                  f"scenarios[{i}].overrides"))
                normalised.append(item)
                continue
            else:
                raise LanesimError(where, f"scenarios[{i}] = {item!r} is not a scenario",
                                   "give a name ('highway3/dense'), a .toml path or a table "
                                   "{ name = ..., label = ..., overrides = ... }")
            entry_overrides.append({})
            normalised.append(item)
        table["scenarios"] = normalised
    seeds = table.get("seeds")
    if isinstance(seeds, dict):
        seed_range = config.build(SeedRange, seeds, f"{where}::seeds")
        table["seeds"] = list(range(seed_range.start, seed_range.start + seed_range.count))
    spec = config.build(SpecFile, table, f"{where}::")
    for key in ("scenarios", "agents", "seeds"):
        if not getattr(spec, key):
            raise LanesimError(where, f"{key} is empty", f"list at least one in '{key}'")
    if len(spec.seeds) > MAX_SEEDS:
        raise LanesimError(where, f"{len(spec.seeds)} seeds", f"a batch runs at most {MAX_SEEDS}")
    for i, seed in enumerate(spec.seeds):
        if not 0 <= seed <= MAX_SEED:
            raise LanesimError(where, f"seeds[{i}] = {seed} is out of range",
                               f"seeds must be between 0 and {MAX_SEED}")
    for key in ("agents", "seeds"):
        values = getattr(spec, key)
        if len(set(values)) != len(values):
            raise LanesimError(where, f"{key} lists {_first_repeat(values)!r} twice",
                               "list each once")
    if spec.baseline and spec.baseline not in spec.agents:
        raise LanesimError(where, f"baseline '{spec.baseline}' is not one of the agents "
                           f"({', '.join(spec.agents)})",
                           "name one of them, or add it to 'agents'")
    return spec, overrides, entry_overrides


def _overrides(value: Any, where: str, key: str) -> dict:
    """Overrides are {section: {key: value}}; the scenario loader checks the keys."""
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise LanesimError(where, f"{key} must be a table of tables",
                           "write e.g. overrides = { episode = { duration_s = 60 } }")
    return {section: dict(values) for section, values in value.items()}


def _first_repeat(values) -> Any:
    seen = set()
    for v in values:
        if v in seen:
            return v
        seen.add(v)
    return None


def resolve(path: Path | None, table: dict | None = None, *, scenarios: list[str] | None = None,
            agents: list[str] | None = None, seeds: list[int] | None = None,
            episodes: int | None = None, out: Path | None = None,
            episode_timeout_s: float | None = None, baseline: str | None = None) -> BatchSpec:
    """Load a spec (file, or ``table`` for one built in code), apply CLI overrides, check all.

    Every scenario is loaded with its overrides and every agent spec parsed here,
    so any mistake is a :class:`LanesimError` before a worker starts or a file is
    written.
    """
    from lanesim.agents.registry import agent_overrides, ego_driver_for
    from lanesim.core.bundled import resolve_scenario_path
    from lanesim.core.scenario import load_scenario

    where = str(path) if path is not None else "batch spec"
    if table is None:
        if path is None:
            raise LanesimError("batch", "no spec given", "pass a spec .toml file")
        table = config.read_toml(path)
    table = dict(table)
    if scenarios is not None:
        table["scenarios"] = list(scenarios)
    if agents is not None:
        table["agents"] = list(agents)
    if seeds is not None:
        table["seeds"] = list(seeds)
    if episodes is not None:
        table["episodes"] = episodes
    if episode_timeout_s is not None:
        table["episode_timeout_s"] = episode_timeout_s
    if baseline is not None:
        table["baseline"] = baseline
    spec, global_overrides, entry_overrides = parse_table(table, where)
    # Scenario paths in a spec file are relative to it; those given on the command line,
    # to the working folder.
    from_file = path is not None and scenarios is None
    base_dir = path.resolve().parent if from_file else Path.cwd()

    resolved = []
    for i, (entry, own) in enumerate(zip(spec.scenarios, entry_overrides, strict=True)):
        merged = {s: dict(v) for s, v in global_overrides.items()}
        for section, values in own.items():
            merged.setdefault(section, {}).update(values)
        ref = _scenario_ref(entry.name, base_dir)
        what = f"scenarios[{i}] '{entry.name}'"
        try:
            resolve_scenario_path(ref)
            load_scenario(ref)  # the scenario file alone first: whose mistake is it?
        except LanesimError as err:
            inside = "" if err.where in (ref, entry.name) else f"{err.where}: "
            raise LanesimError(where, f"{what}: {inside}{err.what}", err.hint) from None
        try:
            scenario = load_scenario(ref, merged)
        except LanesimError as err:
            raise LanesimError(where, f"{what} with the spec's overrides: {err.what}",
                               err.hint) from None
        # The scenario's own name (a file's stem), as `lanesim run` labels its rows.
        label = entry.label or _default_label(load_scenario(ref).name, own)
        table_config = config.to_table(scenario)
        for machine_specific in ("source", "network_file", "name"):
            table_config.pop(machine_specific, None)
        resolved.append(ResolvedScenario(label=label, name=entry.name, ref=ref,
                                         overrides=merged, config=table_config))
    labels = [s.label for s in resolved]
    if len(set(labels)) != len(labels):
        raise LanesimError(where, f"two scenario entries are both labelled "
                           f"'{_first_repeat(labels)}'", "give each entry its own 'label'")

    drivers, needs = {}, {}
    for i, agent in enumerate(spec.agents):
        try:
            drivers[agent] = ego_driver_for(agent)
            needs[agent] = agent_overrides(agent)
        except LanesimError as err:
            raise LanesimError(where, f"agents[{i}] = '{agent}': {err.what}", err.hint) from None

    if out is None:
        stem = path.stem if path is not None else "batch"
        out = Path(spec.out) if spec.out else Path("runs") / stem
    return BatchSpec(source=path, scenarios=tuple(resolved), agents=spec.agents,
                     ego_drivers=drivers, agent_overrides=needs, seeds=spec.seeds,
                     episodes=spec.episodes, out=out,
                     episode_timeout_s=spec.episode_timeout_s or None,
                     agent_files=checkpoint_hashes(spec.agents), baseline=spec.baseline)


def _scenario_ref(name: str, base_dir: Path) -> str:
    """A bundled name stays a name; a file path becomes absolute (workers may cd elsewhere)."""
    candidate = Path(name)
    if candidate.suffix == ".toml" or candidate.is_absolute():
        return str(candidate if candidate.is_absolute() else (base_dir / candidate).resolve())
    return name


def _default_label(name: str, own: dict) -> str:
    if not own:
        return name
    settings = ",".join(f"{section}.{key}={_compact(value)}"
                        for section, values in own.items() for key, value in values.items())
    return f"{name}[{settings}]"


def _compact(value: Any) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return json.dumps(value) if not isinstance(value, str) else value
