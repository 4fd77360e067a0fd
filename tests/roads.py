"""Small real road networks for tests, written as plain XML and built with netconvert."""

from __future__ import annotations

from pathlib import Path

from lanesim.sim.sumo import netconvert


def build_road(folder: Path, name: str, nodes: str, edges: str) -> Path:
    """Write ``<nodes>``/``<edges>`` plain XML into ``folder`` and netconvert it."""
    folder.mkdir(parents=True, exist_ok=True)
    nod, edg, net = (folder / f"{name}.{kind}.xml" for kind in ("nod", "edg", "net"))
    nod.write_text(f"<nodes>{nodes}</nodes>")
    edg.write_text(f"<edges>{edges}</edges>")
    netconvert(["-n", str(nod), "-e", str(edg), "-o", str(net)], f"test road {name}")
    return net


def build_straight_road(folder: Path, lanes: int = 3, length_m: float = 2000.0,
                        speed_mps: float = 30.0, lane_width_m: float = 3.2) -> Path:
    """A straight one-edge road 'e' from x=0 to x=length_m (heading east)."""
    return build_road(
        folder, "r", f'<node id="a" x="0" y="0"/><node id="b" x="{length_m}" y="0"/>',
        f'<edge id="e" from="a" to="b" numLanes="{lanes}" speed="{speed_mps}" '
        f'width="{lane_width_m}"/>')


def build_lane_drop_road(folder: Path) -> Path:
    """Edge 'a' (4 lanes, 1 km) joins edge 'b' (3 lanes, 1 km) heading east."""
    return build_road(
        folder, "d", '<node id="n0" x="0" y="0"/><node id="n1" x="1000" y="0"/>'
        '<node id="n2" x="2000" y="0"/>',
        '<edge id="a" from="n0" to="n1" numLanes="4" speed="30" width="3.2"/>'
        '<edge id="b" from="n1" to="n2" numLanes="3" speed="30" width="3.2"/>')


def short_highway3_scenario(folder: Path, density_veh_h_lane: float, warmup_s: float,
                            duration_s: float) -> str:
    """A highway3 scenario TOML with light warm-up and short episodes, for quick tests."""
    path = folder / "short.toml"
    path.write_text(f'[network]\nname = "highway3"\n[traffic]\n'
                    f'density_veh_h_lane = {density_veh_h_lane:g}\nwarmup_s = {warmup_s:g}\n'
                    f'[episode]\nduration_s = {duration_s:g}\n')
    return str(path)
