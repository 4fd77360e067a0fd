"""Scenarios: one TOML file says which road, what traffic, which ego, how long.

A scenario has the sections ``[network]``, ``[traffic]`` (with
``[[traffic.vehicle_types]]``), ``[ego]``, ``[episode]``, ``[observation]`` and
``[reward]``; every key is optional except the network. Bundled scenarios are
named ``<road>/<scenario>`` (``highway3/dense``) and live next to their road in
``lanesim/data/networks/``; any other path is a user's file, whose relative network path is
resolved from the file's folder. Unknown keys and bad values are errors naming
the file, the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from lanesim.core import config
from lanesim.core.bundled import bundled_net_path, resolve_scenario_path
from lanesim.core.config import option
from lanesim.core.errors import LanesimError
from lanesim.core.observation_config import (  # noqa: F401  (importable from here too)
    GRID_FEATURES,
    IMAGE_EXTENT_M,
    IMAGE_FINE_SIDE_PX,
    KINEMATICS_DEFAULT,
    KINEMATICS_FEATURES,
    MAX_GRID_OBSERVATION_BYTES,
    ObservationConfig,
    check_observation,
)

#: The fidelity reference's SUMO step (``episode.reference = true``).
REFERENCE_STEP_S = 0.1
#: How far beyond the sensor's range a traffic window's edges must lie at least.
WINDOW_MARGIN_M = 100.0

@dataclass(frozen=True)
class NetworkConfig:
    name: str = option("", doc="a bundled road (e.g. 'highway3'); or give 'path'")
    path: str = option("", doc="a .net.xml file, relative to the scenario file")


@dataclass(frozen=True)
class VehicleTypeConfig:
    """One background vehicle type. Its vehicle keys (class, size, top speed, desired-speed
    distribution, share) hold under every ``traffic.driver``; its driver keys (accel,
    decel, sigma, tau, gap, lc_*) are written for 'krauss', 'idm' and 'eidm', while
    'i24_calibrated' sets its own for passenger types (docs: reference/drivers)."""

    id: str = option(doc="vehicle type id, e.g. 'car'")
    share: float = option(doc="fraction of the background traffic", min=0.0, max=1.0,
                          min_open=True)
    vclass: str = option("passenger", doc="SUMO vehicle class",
                         choices=("passenger", "truck", "bus", "motorcycle", "trailer"))
    length_m: float = option(4.5, doc="vehicle length", min=1.0, max=30.0)
    width_m: float = option(1.8, doc="vehicle width", min=0.5, max=3.0)
    max_speed_mps: float = option(40.0, doc="top speed of the vehicle (caps its desired "
                                  "speed)", min=1.0, max=80.0)
    accel_mps2: float = option(2.6, doc="maximum acceleration (SUMO accel; IDM's a)",
                               min=0.1, max=10.0)
    decel_mps2: float = option(4.5, doc="comfortable deceleration (SUMO decel; IDM's b)",
                               min=0.1, max=10.0)
    speed_factor: float = option(1.0, doc="mean desired speed ÷ speed limit", min=0.2,
                                 max=2.0)
    speed_dev: float = option(0.1, doc="spread of the speed factor (std)", min=0.0, max=1.0)
    sigma: float = option(0.5, doc="driver imperfection (Krauss sigma; driver 'krauss' "
                          "only: another driver refuses a value other than 0.5)",
                          min=0.0, max=1.0)
    tau_s: float = option(1.0, doc="desired time headway (SUMO tau; IDM's T)", min=0.1,
                          max=5.0)
    min_gap_m: float = option(2.5, doc="standstill gap (SUMO minGap; IDM's s0)", min=0.0,
                              max=10.0)
    lc_speed_gain: float = option(1.0, doc="eagerness to change lanes for speed (LC2013)",
                                  min=0.0, max=100.0)
    lc_keep_right: float = option(1.0, doc="eagerness to keep right (LC2013)", min=0.0,
                                  max=100.0)


def _default_vehicle_types() -> tuple[VehicleTypeConfig, ...]:
    return (
        VehicleTypeConfig(id="car", share=0.8, speed_factor=0.9, speed_dev=0.1),
        VehicleTypeConfig(id="truck", share=0.2, vclass="truck", length_m=12.0, width_m=2.5,
                          max_speed_mps=25.0, accel_mps2=1.0, decel_mps2=4.0,
                          speed_factor=1.0, speed_dev=0.05),
    )


@dataclass(frozen=True)
class WindowConfig:
    """The ego-centred traffic window; both sides 0 (the default) simulate the whole road."""

    behind_m: float = option(0.0, doc="keep vehicles up to this far behind the ego (0: whole "
                             "road)", min=0.0, max=5000.0)
    ahead_m: float = option(0.0, doc="keep vehicles up to this far ahead of the ego (0: whole "
                            "road)", min=0.0, max=5000.0)
    upkeep_s: float = option(2.0, doc="take vehicles out of SUMO and put ghosts back every "
                             "this many simulated seconds", min=0.5, max=10.0)

    @property
    def enabled(self) -> bool:
        return self.behind_m > 0 and self.ahead_m > 0


#: The background driver presets (``traffic.driver``); each is defined, with its
#: source, in :mod:`lanesim.sim.drivers`.
DRIVERS = ("krauss", "idm", "eidm", "i24_calibrated")


@dataclass(frozen=True)
class TrafficConfig:
    density_veh_h_lane: float = option(800.0, doc="background demand per lane of each "
                                       "source edge", min=0.0, max=3000.0)
    source_density_veh_h_lane: dict[str, float] = option(
        default_factory=dict, doc="per-source-edge demand overriding density_veh_h_lane")
    exit_share: dict[str, float] = option(
        default_factory=dict, min=0.0, max=1.0, min_open=True, max_open=True,
        doc="{ edge = fraction }: at the diverge feeding that edge, that fraction of the "
        "traffic passing takes it and the other branches share the rest evenly; without "
        "it a source's demand is split evenly over its routes")
    warmup_s: float = option(120.0, doc="traffic runs this long before the ego enters",
                             min=0.0, max=3600.0)
    driver: str = option("krauss", choices=DRIVERS,
                         doc="background driver preset: 'krauss' (SUMO's Krauss + LC2013), "
                         "'idm', 'eidm', 'i24_calibrated' (IDM + LC2013 calibrated on the "
                         "I-24 freeway); docs: reference/drivers")
    vehicle_types: tuple[VehicleTypeConfig, ...] = option(
        default_factory=_default_vehicle_types, doc="the background vehicle mix")
    window: WindowConfig = option(
        default_factory=WindowConfig, doc="simulate only the ego's surroundings, e.g. "
        "{ behind_m = 300, ahead_m = 600 } (lanesim.sim.window)")


@dataclass(frozen=True)
class EgoConfig:
    route: tuple[str, ...] = option((), doc="edge ids; default: the longest source→sink path")
    start_lane: int | str = option("random", doc="lane index (0 = rightmost) or 'random'")
    depart_pos_m: float = option(100.0, doc="where on its first edge the ego enters",
                                 min=0.0)
    max_speed_mps: float = option(36.1, doc="the ego's top speed (and target-speed cap)",
                                  min=1.0, max=80.0)
    speed_step_mps: float = option(2.0, doc="target-speed change of FASTER/SLOWER",
                                   min=0.1, max=20.0)
    safety: str = option("sumo", doc="'sumo': SUMO's safety checks; 'none': commands as given",
                         choices=("sumo", "none"))
    length_m: float = option(4.5, doc="ego length", min=1.0, max=30.0)
    width_m: float = option(1.8, doc="ego width", min=0.5, max=3.0)
    accel_mps2: float = option(2.6, doc="ego maximum acceleration", min=0.1, max=10.0)
    decel_mps2: float = option(4.5, doc="ego comfortable deceleration", min=0.1, max=10.0)


@dataclass(frozen=True)
class EpisodeConfig:
    duration_s: float = option(120.0, doc="time limit after the ego enters (truncation)",
                               min=1.0, max=36000.0)
    step_length_s: float = option(0.5, doc="SUMO step; the decision interval must be a whole "
                                  "number of steps (the reference: 0.1)", min=0.01, max=1.0)
    decision_interval_s: float = option(0.5, doc="each action holds this long", min=0.01,
                                        max=10.0)
    reset: str = option("warm_state", doc="'warm_state': start from a cached warmed-up SUMO "
                        "state (lanesim.sim.warm_states); 'warmup': simulate the warm-up each "
                        "reset",
                        choices=("warm_state", "warmup"))
    warm_states: int = option(256, doc="warmed-up states per scenario; an episode starts from "
                              "the one its seed hashes to, continued with its own SUMO seed",
                              min=1, max=4096)
    reference: bool = option(False, doc="run the fidelity reference instead: 0.1 s steps, the "
                             "whole road, a simulated warm-up (ignores step_length_s, reset "
                             "and traffic.window)")
    lane_change_duration_s: float = option(2.0, doc="time a lane change takes (visible)",
                                           min=0.0, max=10.0)
    time_to_teleport_s: float = option(-1.0, doc="SUMO teleports stuck vehicles after "
                                       "this; <= 0 never")


@dataclass(frozen=True)
class RewardConfig:
    speed_weight: float = option(1.0, doc="× ego speed ÷ ego max speed, each decision")
    collision_penalty: float = option(-10.0, doc="added once on a collision", max=0.0)
    lane_change_cost: float = option(-0.05, doc="added per lane change started", max=0.0)
    lane_centre_weight: float = option(0.1, doc="× exp(-1.2·d) (AirSim), 0 below 2 m/s")
    refused_action_cost: float = option(0.0, doc="added when a request is refused or "
                                        "impossible", max=0.0)
    headway_weight: float = option(0.0, doc="× max(0, 1 − headway ÷ headway_s) each "
                                   "decision; headway = leader gap ÷ ego speed (0: off)",
                                   max=0.0)
    headway_s: float = option(1.5, doc="headway below which the headway term costs",
                              min=0.1, max=10.0)


#: Most egos one SUMO hosts: each has its own observation stacks and KPI tracker.
MAX_EGOS = 64
PLACEMENTS = ("together", "spread")


@dataclass(frozen=True)
class EgosConfig:
    """How many egos share one SUMO, and where they start (lanesim.env.multi)."""

    count: int = option(1, min=1, max=MAX_EGOS, doc="egos in one simulation, each with "
                        "its own observation, reward terms, KPI row and safety mode")
    placement: str = option("together", choices=PLACEMENTS, doc="'together': a group in "
                            "the same traffic that can interact and collide; 'spread': "
                            "far enough apart that no ego ever sees another (independent "
                            "episodes, for throughput)")
    gap_m: float = option(40.0, min=10.0, max=500.0, doc="'together': distance along the "
                          "route between neighbouring egos of the group at the start")
    spacing_m: float = option(0.0, min=0.0, max=20_000.0, doc="'spread': distance along the "
                              "route between neighbouring egos (0: spread evenly over the "
                              "route, leaving the last ego an episode's drive, and at least "
                              "twice the observation reach plus 100 m)")


def default_sections() -> dict:
    """Every section of a scenario with its keys at their defaults, as
    :func:`~lanesim.core.config.to_table` writes them: what a key that an older lanesim
    did not have stood for (a run folder's record without ``traffic.driver`` ran
    ``krauss``)."""
    sections = {"network": NetworkConfig(), "traffic": TrafficConfig(), "ego": EgoConfig(),
                "episode": EpisodeConfig(), "observation": ObservationConfig(),
                "reward": RewardConfig(), "egos": EgosConfig()}
    return {name: config.to_table(section) for name, section in sections.items()}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``network_file`` is resolved to an absolute path."""

    name: str
    source: Path | None
    network_file: Path
    network: NetworkConfig
    traffic: TrafficConfig
    ego: EgoConfig
    episode: EpisodeConfig
    observation: ObservationConfig
    reward: RewardConfig
    egos: EgosConfig = EgosConfig()

    @property
    def step_length_s(self) -> float:
        """The SUMO step in force (the reference's 0.1 s when ``episode.reference``)."""
        return REFERENCE_STEP_S if self.episode.reference else self.episode.step_length_s

    @property
    def steps_per_decision(self) -> int:
        return round(self.episode.decision_interval_s / self.step_length_s)

    @property
    def reset_mode(self) -> str:
        return "warmup" if self.episode.reference else self.episode.reset

    @property
    def window(self) -> WindowConfig | None:
        """The traffic window in force, or None for the whole road."""
        window = self.traffic.window
        return window if window.enabled and not self.episode.reference else None

    @property
    def spread_spacing_m(self) -> float:
        """The least route distance between neighbouring ``spread`` egos:
        ``egos.spacing_m``, or twice the observation reach plus a margin, so that no
        ego's surroundings reach another's, and with a traffic window at least its
        length, so that no two egos' windows overlap."""
        if self.egos.spacing_m > 0:
            return self.egos.spacing_m
        apart = 2.0 * (self.observation.reach_m + WINDOW_MARGIN_M)
        window = self.window
        return max(apart, window.behind_m + window.ahead_m) if window is not None else apart

    def replace(self, **sections) -> Scenario:
        """A copy with whole sections or section keys changed, re-validated."""
        table = merge_overrides(table_only(config.to_table(self)), sections)
        return from_table(table_only(table), self.name, self.source, _base_dir(self.source))


def merge_overrides(*tables: dict) -> dict:
    """Section-wise merge of ``{section: {key: value}}`` tables, later ones winning."""
    out: dict = {}
    for table in tables:
        for section, values in table.items():
            out.setdefault(section, {}).update(values)
    return out


_SECTIONS = {
    "network": NetworkConfig, "traffic": TrafficConfig, "ego": EgoConfig,
    "episode": EpisodeConfig, "observation": ObservationConfig, "reward": RewardConfig,
    "egos": EgosConfig,
}


def table_only(table: dict) -> dict:
    return {k: v for k, v in table.items() if k in _SECTIONS}


def _base_dir(source: Path | None) -> Path:
    return source.parent if source is not None else Path.cwd()


def load_scenario(name_or_path: str | Path, overrides: dict | None = None) -> Scenario:
    """Read and validate a scenario; ``overrides`` are merged per section first."""
    name, path = resolve_scenario_path(name_or_path)
    table = config.read_toml(path)
    for section, values in (overrides or {}).items():
        if not isinstance(values, dict):
            raise LanesimError(path, f"override for '{section}' is not a table",
                               "give overrides as {section: {key: value}}")
        table.setdefault(section, {}).update(values)
    return from_table(table, name, path.resolve(), path.resolve().parent)


def from_table(table: dict, name: str, source: Path | None, base_dir: Path) -> Scenario:
    where = str(source) if source else name
    unknown = [k for k in table if k not in _SECTIONS]
    if unknown:
        raise LanesimError(where, f"unknown section '[{unknown[0]}]'",
                           f"allowed: {', '.join(f'[{s}]' for s in _SECTIONS)}")
    sections = {}
    for key, cls in _SECTIONS.items():
        value = table.get(key, {})
        if not isinstance(value, dict):
            raise LanesimError(where, f"'{key}' must be a table", f"write it as [{key}]")
        sections[key] = config.build(cls, value, f"{where}::{key}")
    traffic: TrafficConfig = sections["traffic"]
    shares = sum(v.share for v in traffic.vehicle_types)
    if traffic.vehicle_types and abs(shares - 1.0) > 1e-6:
        raise LanesimError(where, f"traffic.vehicle_types shares add up to {shares:g}",
                           "make the shares add up to 1")
    ids = [v.id for v in traffic.vehicle_types]
    if len(set(ids)) != len(ids) or "ego" in ids:
        raise LanesimError(where, "traffic.vehicle_types ids must be unique and not 'ego'",
                           "rename the duplicated type")
    ego: EgoConfig = sections["ego"]
    if isinstance(ego.start_lane, str) and ego.start_lane != "random":
        raise LanesimError(where, f"ego.start_lane = {ego.start_lane!r} is not allowed",
                           "give a lane index (0 = rightmost) or 'random'")
    episode: EpisodeConfig = sections["episode"]
    step_s = REFERENCE_STEP_S if episode.reference else episode.step_length_s
    steps = episode.decision_interval_s / step_s
    if round(steps) < 1 or abs(steps - round(steps)) > 1e-6:
        key = "the reference's step" if episode.reference else "episode.step_length_s"
        raise LanesimError(where, f"episode.decision_interval_s = "
                           f"{episode.decision_interval_s:g} is not a whole number of SUMO "
                           f"steps of {step_s:g} s ({key})",
                           f"make it a multiple of {step_s:g} s")
    window: WindowConfig = traffic.window
    if (window.behind_m > 0) != (window.ahead_m > 0):
        raise LanesimError(where, "traffic.window needs both behind_m and ahead_m",
                           "give both (e.g. { behind_m = 300, ahead_m = 600 }) or neither")
    check_observation(sections["observation"], where)
    reach_m = sections["observation"].reach_m + WINDOW_MARGIN_M
    if window.enabled and min(window.behind_m, window.ahead_m) < reach_m:
        raise LanesimError(where, f"traffic.window sides must be at least {reach_m:g} m",
                           "vehicles enter at the window's edges: keep them out of sensor "
                           f"range ({WINDOW_MARGIN_M:g} m beyond observation.sensor_range_m)")
    network_file = _network_file(sections["network"], where, base_dir)
    return Scenario(name=name, source=source, network_file=network_file, **sections)


def _network_file(network: NetworkConfig, where: str, base_dir: Path) -> Path:

    if bool(network.name) == bool(network.path):
        raise LanesimError(where, "[network] needs exactly one of 'name' or 'path'",
                           "name = 'highway3' for a bundled road, path = 'my.net.xml' for yours")
    if network.name:
        return bundled_net_path(network.name)
    path = (base_dir / network.path).resolve()
    if not path.is_file():
        raise LanesimError(where, f"network.path: no such file {path}",
                           "give the .net.xml path relative to the scenario file")
    return path


def describe(cls: type = Scenario) -> list[tuple[str, str, object, str]]:
    """(section, key, default, doc) for every scenario key, for docs and --help."""
    rows = []
    for section, section_cls in _SECTIONS.items():
        for f in dataclasses.fields(section_cls):
            default = f.default if f.default is not dataclasses.MISSING else (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
            rows.append((section, f.name, config.to_table(default), f.metadata.get("doc", "")))
    return rows
