"""Background traffic and the ego's vehicle type, written as a SUMO route file.

Works for any network: every source→sink route of the network gets a flow; a
source edge's demand (veh/h per lane × its lane count) is split evenly over the
routes that start there. Arrivals are random (exponential headways,
``period="exp(rate)"``), drawn by SUMO from its ``--seed``, so the same seed
gives the same traffic. The vehicle mix is a ``vTypeDistribution`` of the
scenario's types with normally distributed speed factors and Krauss ``sigma``
as driver imperfection. Files go into a per-run temporary folder, never next to
the user's network.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

from lanesim.core.scenario import EgoConfig, Scenario, VehicleTypeConfig
from lanesim.sim.network import RoadNetwork

EGO_TYPE_ID = "ego"
BACKGROUND_DIST_ID = "background"


def _vtype_attrs(v: VehicleTypeConfig) -> dict[str, str]:
    lo = max(0.2, v.speed_factor - 3 * v.speed_dev)
    hi = v.speed_factor + 3 * v.speed_dev
    return {
        "id": v.id, "vClass": v.vclass, "length": f"{v.length_m:g}", "width": f"{v.width_m:g}",
        "maxSpeed": f"{v.max_speed_mps:g}", "accel": f"{v.accel_mps2:g}",
        "decel": f"{v.decel_mps2:g}", "sigma": f"{v.sigma:g}", "tau": f"{v.tau_s:g}",
        "minGap": f"{v.min_gap_m:g}",
        "speedFactor": f"normc({v.speed_factor:g},{v.speed_dev:g},{lo:g},{hi:g})",
        "lcSpeedGain": f"{v.lc_speed_gain:g}", "lcKeepRight": f"{v.lc_keep_right:g}",
        "probability": f"{v.share:g}",
    }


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
    from lanesim.core.errors import LanesimError

    where = str(scenario.source or scenario.name)
    for a, b in zip(route, route[1:], strict=False):
        if a not in network.edges or b not in network.edges[a].outgoing:
            raise LanesimError(where, f"ego.route: no connection from '{a}' to '{b}'",
                               "list consecutive edge ids of the network")
    if route[-1] not in network.edges:
        raise LanesimError(where, f"ego.route: no edge '{route[-1]}' in the network",
                           f"edges: {', '.join(sorted(network.edges))}")
    return route


def write_route_file(scenario: Scenario, network: RoadNetwork, folder: Path) -> Path:
    """Write ``traffic.rou.xml`` for the scenario into ``folder``; return its path."""
    traffic = scenario.traffic
    root = ET.Element("routes")
    ET.SubElement(root, "vType", ego_vtype_attrs(scenario.ego))
    dist = ET.SubElement(root, "vTypeDistribution", {"id": BACKGROUND_DIST_ID})
    for vtype in traffic.vehicle_types:
        ET.SubElement(dist, "vType", _vtype_attrs(vtype))

    by_source: dict[str, list[tuple[str, ...]]] = defaultdict(list)
    for route in network.routes:
        by_source[route[0]].append(route)
    end_s = traffic.warmup_s + scenario.episode.duration_s + 600.0
    for n, (source, routes) in enumerate(sorted(by_source.items())):
        density = traffic.source_density_veh_h_lane.get(source, traffic.density_veh_h_lane)
        veh_per_h = density * network.edges[source].lane_count / len(routes)
        for k, route in enumerate(routes):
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
