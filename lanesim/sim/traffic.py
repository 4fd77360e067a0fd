"""Background traffic and the ego's vehicle type, written as a SUMO route file.

Works for any network: every source→sink route of the network gets a flow; a
source edge's demand (veh/h per lane × its lane count) is split evenly over the
routes that start there, or, with ``traffic.exit_share``, by the share of each
branch the route takes at the diverges it passes (:func:`route_weights`).
Arrivals are random (exponential headways, ``period="exp(rate)"``), drawn by
SUMO from its ``--seed``, so the same seed gives the same traffic. The vehicle
mix is a ``vTypeDistribution`` of the scenario's types with normally
distributed speed factors, driven by the ``traffic.driver`` preset
(:mod:`lanesim.sim.drivers`). Files go into a per-run temporary folder, never
next to the user's network.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

from lanesim.core.errors import LanesimError
from lanesim.core.scenario import EgoConfig, Scenario
from lanesim.sim.drivers import check_vehicle_types, driver_preset, vtype_attrs
from lanesim.sim.network import RoadNetwork

EGO_TYPE_ID = "ego"
BACKGROUND_DIST_ID = "background"


def ego_vtype_attrs(ego: EgoConfig) -> dict[str, str]:
    """The ego's type: the same for the RL ego and the `sumo` baseline driver."""
    return {
        "id": EGO_TYPE_ID, "vClass": "passenger", "length": f"{ego.length_m:g}",
        "width": f"{ego.width_m:g}", "maxSpeed": f"{ego.max_speed_mps:g}",
        "accel": f"{ego.accel_mps2:g}", "decel": f"{ego.decel_mps2:g}", "sigma": "0",
        # Desired speed = the ego's max speed (capped by the lane's limit × factor).
        "speedFactor": "1.2", "color": "1,0,0",
    }


def ego_route(scenario: Scenario, network: RoadNetwork) -> tuple[str, ...]:
    """The configured ego route (checked) or the network's longest usable route."""
    route = scenario.ego.route
    if not route:
        return network.check_usable()
    where = str(scenario.source or scenario.name)
    for a, b in zip(route, route[1:], strict=False):
        if a not in network.edges or b not in network.edges[a].outgoing:
            raise LanesimError(where, f"ego.route: no connection from '{a}' to '{b}'",
                               "list consecutive edge ids of the network")
    if route[-1] not in network.edges:
        raise LanesimError(where, f"ego.route: no edge '{route[-1]}' in the network",
                           f"edges: {', '.join(sorted(network.edges))}")
    return route


def _branches(network: RoadNetwork, edge_id: str) -> list[str]:
    """The edges a route may continue on after ``edge_id``, as routes are walked."""
    return [e for e in network.edges[edge_id].outgoing if e in network.edges]


def diverges(network: RoadNetwork) -> dict[str, list[str]]:
    """Each edge with two or more branches (a diverge: an exit, a fork) → its branches
    (sorted)."""
    out = {e: sorted(_branches(network, e)) for e in sorted(network.edges)}
    return {e: b for e, b in out.items() if len(b) >= 2}


def branch_shares(network: RoadNetwork, exit_share: dict[str, float],
                  where: str) -> dict[tuple[str, str], float]:
    """(diverge edge, branch) → the fraction of the diverge's traffic taking that branch:
    the branch's ``exit_share``, or an even part of what the diverge's given shares
    leave. Refuses an unknown edge, one after no diverge, a share outside (0, 1), and
    a diverge whose given shares leave nothing (or, all given, do not add up to 1)."""
    forks = diverges(network)
    after = sorted({b for branches in forks.values() for b in branches})
    for edge, share in exit_share.items():
        key = f"traffic.exit_share.{edge}"
        if edge not in network.edges:
            raise LanesimError(where, f"{key}: no edge '{edge}' in the network",
                               f"edges after a diverge: {', '.join(after) or 'none'}")
        if edge not in after:
            raise LanesimError(where, f"{key}: edge '{edge}' follows no diverge (every "
                               "edge before it leads only to it)", "name an edge after a "
                               f"diverge: {', '.join(after) or 'the network has none'}")
        if not 0.0 < share < 1.0:
            raise LanesimError(where, f"{key} = {share!r} is out of range",
                               "a share must be > 0 and < 1")
    shares: dict[tuple[str, str], float] = {}
    for fork, branches in forks.items():
        given = {b: exit_share[b] for b in branches if b in exit_share}
        rest = [b for b in branches if b not in given]
        total = sum(given.values())
        if rest and total >= 1.0:
            raise LanesimError(where, f"traffic.exit_share: the shares after edge '{fork}' "
                               f"({', '.join(given)}) add up to {total:g}, leaving nothing "
                               f"for {', '.join(rest)}", "make them add up to less than 1")
        if not rest and abs(total - 1.0) > 1e-9:
            raise LanesimError(where, f"traffic.exit_share: the shares of every branch "
                               f"after edge '{fork}' add up to {total:g}",
                               "make them add up to 1, or leave one branch out to take "
                               "the rest")
        for b in branches:
            shares[fork, b] = given[b] if b in given else (1.0 - total) / len(rest)
    return shares


def route_weights(network: RoadNetwork, routes: list[tuple[str, ...]],
                  shares: dict[tuple[str, str], float]) -> list[float]:
    """Each route's share of its source's demand: the product of the branch shares at
    the diverges it passes, normalised over ``routes`` (one source's routes)."""
    raw = []
    for route in routes:
        weight = 1.0
        for a, b in zip(route, route[1:], strict=False):
            weight *= shares.get((a, b), 1.0)
        raw.append(weight)
    total = sum(raw)
    return [w / total for w in raw]


def check_traffic(scenario: Scenario, network: RoadNetwork
                  ) -> dict[tuple[str, str], float] | None:
    """Refuse what the traffic section asks of this network or driver that cannot be
    (before anything runs: :class:`~lanesim.sim.episode_start.TrafficStart` calls it);
    return the branch shares of ``traffic.exit_share``, or None without it."""
    traffic = scenario.traffic
    where = str(scenario.source or scenario.name)
    check_vehicle_types(driver_preset(traffic.driver), traffic.vehicle_types, where)
    return branch_shares(network, traffic.exit_share, where) if traffic.exit_share else None


#: When the flows of a simulation that lives across episodes (many egos that respawn)
#: stop: never, in practice (31 years of simulated time).
OPEN_END_S = 1e9


def write_route_file(scenario: Scenario, network: RoadNetwork, folder: Path, *,
                     open_ended: bool = False) -> Path:
    """Write ``traffic.rou.xml`` for the scenario into ``folder``; return its path.

    The flows run through the warm-up, an episode and 10 minutes more; ``open_ended``
    flows run on (:data:`OPEN_END_S`): for a simulation that is not restarted for each
    episode, whose road would empty once they stopped."""
    traffic = scenario.traffic
    shares = check_traffic(scenario, network)
    preset = driver_preset(traffic.driver)
    root = ET.Element("routes")
    ET.SubElement(root, "vType", ego_vtype_attrs(scenario.ego))
    dist = ET.SubElement(root, "vTypeDistribution", {"id": BACKGROUND_DIST_ID})
    for vtype in traffic.vehicle_types:
        ET.SubElement(dist, "vType", vtype_attrs(preset, vtype))

    by_source: dict[str, list[tuple[str, ...]]] = defaultdict(list)
    for route in network.routes:
        by_source[route[0]].append(route)
    end_s = OPEN_END_S if open_ended else traffic.warmup_s + scenario.episode.duration_s + 600.0
    for n, (source, routes) in enumerate(sorted(by_source.items())):
        density = traffic.source_density_veh_h_lane.get(source, traffic.density_veh_h_lane)
        source_veh_per_h = density * network.edges[source].lane_count
        if shares is None:  # an even split, computed as it always was
            flows = [source_veh_per_h / len(routes)] * len(routes)
        else:
            flows = [source_veh_per_h * w for w in route_weights(network, routes, shares)]
        for k, (route, veh_per_h) in enumerate(zip(routes, flows, strict=True)):
            route_id = f"bg{n}_{k}"
            ET.SubElement(root, "route", {"id": route_id, "edges": " ".join(route)})
            if veh_per_h <= 0:
                continue
            ET.SubElement(root, "flow", {
                "id": f"f{n}_{k}", "type": BACKGROUND_DIST_ID, "route": route_id,
                "begin": "0", "end": f"{end_s:g}", "period": f"exp({veh_per_h / 3600:.6g})",
                "departLane": "best", "departSpeed": "max", "departPos": "base",
            })
    ET.indent(root)
    path = folder / "traffic.rou.xml"
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path
