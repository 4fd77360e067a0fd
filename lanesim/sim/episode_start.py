"""How an episode's background traffic starts: the route file, SUMO's options,
and the warmed-up state (loaded from the cache, trimmed to the traffic window
when there is one) or the warm-up simulated at the reset."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from lanesim.core.scenario import Scenario
from lanesim.sim.network import Edge, RoadNetwork
from lanesim.sim.sumo import Simulation, SumoConfig
from lanesim.sim.traffic import check_traffic, write_route_file
from lanesim.sim.warm_states import Trim, WarmGhosts, WarmStates
from lanesim.sim.window import TrafficWindow


class TrafficStart:
    """Starts SUMO with a scenario's warmed-up background traffic, episode after episode.

    Owns the generated route file (in a temporary folder removed by :meth:`close`)
    and the pool of warmed-up states (:mod:`lanesim.sim.warm_states`).
    """

    def __init__(self, scenario: Scenario, network: RoadNetwork, route: tuple[str, ...],
                 window: TrafficWindow | None, *, eager_insert: bool = False,
                 open_ended: bool = False) -> None:
        """``window``: the single ego's window, whose warm states hold only its start's
        surroundings; ``eager_insert``: vehicles are put back into SUMO (a window that
        warm states are not trimmed for, as many egos' windows); ``open_ended``: the
        traffic flows never stop (a simulation that lives across episodes)."""
        self.scenario, self.network, self.route, self.window = scenario, network, route, window
        self.open_ended = open_ended
        check_traffic(scenario, network)  # a bad driver or exit share: refused before a run
        self.eager_insert = eager_insert or window is not None
        self._folder: Path | None = None
        self._route_file: Path | None = None
        self.warm_states: WarmStates | None = None

    def depart_m(self, first_edge: Edge) -> float:
        """Where the ego enters on the first edge of its route."""
        return min(self.scenario.ego.depart_pos_m, first_edge.length_m - 1.0)

    def begin(self, sim: Simulation, seed: int) -> WarmGhosts | None:
        """Start ``sim`` at the end of the warm-up for an episode with SUMO seed
        ``seed``; returns the vehicles a trimmed warm state left out (or None)."""
        sc = self.scenario
        if sc.reset_mode == "warm_state":
            return self.pool().start(sim, seed)
        sim.start(self.sumo_config(seed, None))
        warmup_steps = round(sc.traffic.warmup_s / sc.step_length_s)
        if warmup_steps:
            sim.advance(warmup_steps)
        return None

    def pool(self) -> WarmStates:
        """The scenario's warmed-up states (made on first use)."""
        if self.warm_states is None:
            trim = None
            if self.window is not None:  # states hold only the window at the ego's start
                first = self.network.edges[self.route[0]]
                centre = self.window.coords.s(first.id, self.depart_m(first)) or 0.0
                window = self.window
                trim = Trim(lambda sim: window.trim(sim, centre), window.trim_recipe(centre))
            self.warm_states = WarmStates(self.scenario, self._routes(), self.sumo_config,
                                          trim=trim)
        return self.warm_states

    def _routes(self) -> Path:
        if self._route_file is None:
            self._folder = Path(tempfile.mkdtemp(prefix="lanesim-"))
            self._route_file = write_route_file(self.scenario, self.network, self._folder,
                                                open_ended=self.open_ended)
        return self._route_file

    def sumo_config(self, seed: int, load_state: Path | None) -> SumoConfig:
        sc = self.scenario
        return SumoConfig(
            net_file=sc.network_file, route_files=(self._routes(),), seed=seed,
            step_length_s=sc.step_length_s,
            lane_change_duration_s=sc.episode.lane_change_duration_s,
            time_to_teleport_s=sc.episode.time_to_teleport_s, load_state=load_state,
            # The window puts vehicles back anywhere on an edge: one vehicle waiting
            # to enter at the edge's start must not hold up the others (SUMO's default).
            extra_args=("--eager-insert", "true") if self.eager_insert else ())

    def close(self) -> None:
        """Remove the route file's folder; the next episode writes it again."""
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = self._route_file = None
            self.warm_states = None
