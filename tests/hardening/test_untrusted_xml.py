"""XML from outside is read by a parser that refuses DTDs and entities before SUMO,
netconvert or sumolib sees it: a user's plain XML and networks (refused in one line),
and cached warm states (rebuilt, with one warning line: they are a cache).

SUMO's parser (Xerces) expands a DTD's entities and opens what an external DTD, an
external entity or a schema location names. Each crafted file here names a FIFO
that a watcher thread keeps trying to open for writing: that open succeeds only
while someone has the FIFO open for reading, so ``fifo.opened`` tells whether any
program followed the reference (and the watcher's open lets that program go on,
so a regression fails the test instead of hanging it). The "billion laughs" payloads
are small (a few levels), and every test that runs SUMO has a timeout; the tests
that do not run SUMO are guarded by the SUMO tripwire (tests/conftest.py), so they
also show that netconvert and SUMO never started.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import time
from pathlib import Path

import pytest

from lanesim.core.bundled import bundled_net_path
from lanesim.core.errors import LanesimError
from lanesim.env import LanesimEnv
from lanesim.sim.sumo.untrusted_xml import UnsafeXmlError, check_xml_file

SUMO_SCHEMA = "http://sumo.dlr.de/xsd/nodes_file.xsd"
XSI = 'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'


class Fifo:
    """A FIFO and a thread that notices when anyone opens it for reading."""

    def __init__(self, path: Path) -> None:
        self.path = path
        os.mkfifo(path)
        self.opened: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.is_set():
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:  # ENXIO: no reader
                time.sleep(0.002)
                continue
            self.opened.append(time.monotonic())
            os.close(fd)  # the reader sees end of file and goes on

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


@pytest.fixture
def fifo(tmp_path):
    watched = Fifo(tmp_path / "watched.fifo")
    yield watched
    watched.stop()


def laughs_dtd(root: str, fifo: Fifo, levels: int = 4) -> str:
    """A DTD with an external parameter entity (the FIFO) and a small billion laughs."""
    entities = "".join(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">' for i in range(1, levels + 1))
    return (f'<!DOCTYPE {root} [<!ENTITY % outside SYSTEM "{fifo.path}"> %outside; '
            f'<!ENTITY lol0 "lol">{entities}]>\n')


def with_doctype(text: str, root: str, doctype: str) -> str:
    """``text`` with ``doctype`` just before its root element ``<root``."""
    at = text.index(f"<{root}")
    return text[:at] + doctype + text[at:]


# --------------------------------------------------------------------------- the parser


@pytest.mark.parametrize("doctype", [
    '<!DOCTYPE nodes [<!ENTITY x "1">]>',
    '<!DOCTYPE nodes SYSTEM "{fifo}">',
    '<!DOCTYPE nodes PUBLIC "-//x//y" "{fifo}">',
    '<!DOCTYPE nodes [<!ENTITY % p SYSTEM "{fifo}"> %p;]>',
    '<!DOCTYPE nodes [<!ENTITY x SYSTEM "{fifo}">]>',
    '<!DOCTYPE nodes>',
])
def test_the_parser_refuses_any_dtd_without_following_it(tmp_path, fifo, doctype):
    path = tmp_path / "r.nod.xml"
    path.write_text(f'<?xml version="1.0"?>\n{doctype.format(fifo=fifo.path)}\n'
                    '<nodes><node id="a" x="0" y="0"/></nodes>\n')
    with pytest.raises(UnsafeXmlError, match=r"declares a DTD") as refused:
        check_xml_file(path)
    assert refused.value.where.startswith(f"{path}:2:")
    assert not fifo.opened


def test_the_parser_refuses_a_small_billion_laughs(tmp_path, fifo):
    path = tmp_path / "r.nod.xml"
    path.write_text(laughs_dtd("nodes", fifo) + '<nodes><node id="&lol4;" x="0" y="0"/></nodes>')
    with pytest.raises(UnsafeXmlError, match="DTDs and entities are refused"):
        check_xml_file(path)
    assert not fifo.opened


@pytest.mark.parametrize("attribute", [
    'xsi:noNamespaceSchemaLocation="file://{fifo}"',
    'xsi:noNamespaceSchemaLocation="{fifo}"',
    'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/../../../../{fifo}"',
    'xsi:schemaLocation="urn:x file://{fifo}"',
    'xsi:noNamespaceSchemaLocation=""',
])
def test_the_parser_refuses_schemas_other_than_sumos(tmp_path, fifo, attribute):
    path = tmp_path / "r.nod.xml"
    path.write_text(f'<nodes {XSI} {attribute.format(fifo=fifo.path)}>'
                    '<node id="a" x="0" y="0"/></nodes>')
    with pytest.raises(UnsafeXmlError, match="only SUMO's own"):
        check_xml_file(path)
    assert not fifo.opened


def test_a_schema_location_deeper_in_the_file_or_under_another_prefix_is_refused(tmp_path):
    path = tmp_path / "r.edg.xml"
    path.write_text('<edges xmlns:s="http://www.w3.org/2001/XMLSchema-instance">'
                    '<edge id="e" from="a" to="b" s:noNamespaceSchemaLocation="/dev/zero"/>'
                    '</edges>')
    with pytest.raises(UnsafeXmlError, match="only SUMO's own"):
        check_xml_file(path)


def test_sumos_own_files_pass(tmp_path):
    path = tmp_path / "r.nod.xml"
    path.write_text(f'<?xml version="1.0" encoding="UTF-8"?>\n<!-- made by hand -->\n'
                    f'<nodes {XSI} xsi:noNamespaceSchemaLocation="{SUMO_SCHEMA}">'
                    '<node id="a" x="0" y="0"/></nodes>\n')
    check_xml_file(path)
    for name in ("highway3", "highway4_curved", "onramp", "lanedrop"):
        net = bundled_net_path(name)
        check_xml_file(net)
        for source in net.parent.glob("*.xml"):
            check_xml_file(source)


def test_an_undeclared_entity_is_malformed_xml_and_a_fifo_is_not_a_file(tmp_path, fifo):
    path = tmp_path / "r.nod.xml"
    path.write_text('<nodes><node id="&x;" x="0" y="0"/></nodes>')
    with pytest.raises(Exception, match=r"r\.nod\.xml:1:\d+: malformed XML: undefined entity"):
        check_xml_file(path)
    with pytest.raises(Exception, match="is not a regular file"):
        check_xml_file(fifo.path)  # returns at once: the check never blocks on it
    assert not fifo.opened


# --------------------------------------------------------------------------- net build


def _plain_road(folder: Path) -> dict[str, Path]:
    """Hand-written plain XML of a 1 km two-lane road, with types and connections."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {
        "nod": '<nodes>\n<node id="a" x="0" y="0"/>\n<node id="b" x="500" y="0"/>\n'
               '<node id="c" x="1000" y="0"/>\n</nodes>\n',
        "edg": '<edges>\n<edge id="e1" from="a" to="b" type="hw"/>\n'
               '<edge id="e2" from="b" to="c" type="hw"/>\n</edges>\n',
        "typ": '<types>\n<type id="hw" numLanes="2" speed="30"/>\n</types>\n',
        "con": '<connections>\n<connection from="e1" to="e2"/>\n</connections>\n',
    }
    paths = {}
    for kind, text in files.items():
        paths[kind] = folder / f"road.{kind}.xml"
        paths[kind].write_text(text)
    return paths


ROOTS = {"nod": "nodes", "edg": "edges", "typ": "types", "con": "connections"}


@pytest.mark.parametrize("kind", sorted(ROOTS))
def test_net_build_refuses_a_dtd_in_any_plain_xml_before_netconvert(tmp_path, run_cli,
                                                                     fifo, kind):
    # No sumo mark: the tripwire fails this test if netconvert starts.
    paths = _plain_road(tmp_path / "road")
    text = paths[kind].read_text()
    paths[kind].write_text(with_doctype(text, ROOTS[kind], f'<!DOCTYPE {ROOTS[kind]} '
                                        f'SYSTEM "{fifo.path}">\n'))
    result = run_cli("net", "build", tmp_path / "road")
    assert result.status == 2
    line = result.error_line()
    assert f"{paths[kind]}:1:" in line and "declares a DTD" in line, line
    assert not fifo.opened
    assert not (tmp_path / "road" / "road.net.xml").exists()
    assert not (tmp_path / "road" / "build.json").exists()


def test_net_build_refuses_a_billion_laughs_in_the_edges(tmp_path, run_cli, fifo):
    paths = _plain_road(tmp_path / "road")
    paths["edg"].write_text(laughs_dtd("edges", fifo) + paths["edg"].read_text()
                            .replace('id="e1"', 'id="&lol4;"'))
    line = run_cli("net", "build", tmp_path / "road").error_line()
    assert f"{paths['edg']}:1:" in line and "DTDs and entities are refused" in line
    assert not fifo.opened


# --------------------------------------------------------------------------- a user's network


@pytest.fixture
def crafted_net(tmp_path, fifo) -> Path:
    """highway3's network with a DTD naming the FIFO and a small billion laughs."""
    text = bundled_net_path("highway3").read_text()
    path = tmp_path / "mine" / "mine.net.xml"
    path.parent.mkdir()
    crafted = with_doctype(text, "net ", laughs_dtd("net", fifo))
    path.write_text(crafted.replace('<net version="', '<net lol="&lol4;" version="', 1))
    return path


@pytest.mark.parametrize("command", [
    ("net", "check"), ("net", "info"), ("net", "export-plain"), ("net", "edit"),
    ("net", "show", "--out", "{tmp}/net.png")])
def test_net_commands_refuse_a_crafted_network_before_sumo_reads_it(tmp_path, run_cli,
                                                                   crafted_net, fifo, command):
    args = [a.format(tmp=tmp_path) for a in command]
    result = run_cli(*args[:2], crafted_net, *args[2:])
    assert result.status == 2
    line = result.error_line()
    assert f"{crafted_net}:" in line and "declares a DTD" in line, line
    assert not fifo.opened
    assert not (tmp_path / "net.png").exists()
    assert sorted(p.name for p in crafted_net.parent.iterdir()) == ["mine.net.xml"]


def test_run_with_a_users_crafted_network_is_one_line_and_writes_nothing(tmp_path, run_cli,
                                                                        crafted_net, fifo):
    scenario = tmp_path / "mine.toml"
    scenario.write_text('[network]\npath = "mine/mine.net.xml"\n')
    out = tmp_path / "out"
    result = run_cli("run", scenario, "--out", out)
    assert result.status == 2
    line = result.error_line()
    assert f"{crafted_net}:" in line and "declares a DTD" in line, line
    assert not fifo.opened
    assert not out.exists()


# --------------------------------------------------------------------------- warm states

WARM_SCENARIO = """\
[network]
name = "highway3"
[traffic]
density_veh_h_lane = 600
warmup_s = 20
[episode]
duration_s = 5
step_length_s = 0.5
reset = "warm_state"
warm_states = 1
"""


def kpi_row(env: LanesimEnv, seed: int) -> dict:
    env.reset(seed=seed)
    while True:
        _, _, terminated, truncated, info = env.step(1)
        if terminated or truncated:
            row = dict(info["kpi"])
            row.pop("wall_time_s")
            return row


def craft_state(state: Path, record: Path, doctype: str) -> None:
    """Put ``doctype`` into a warm state and make its record match it, as an
    attacker who can write the cache folder would."""
    state.write_text(with_doctype(state.read_text(), "snapshot ", doctype)
                     .replace("<snapshot ", '<snapshot lol="&lol4;" ', 1))
    meta = json.loads(record.read_text())
    meta["sha256"] = hashlib.sha256(state.read_bytes()).hexdigest()
    record.write_text(json.dumps(meta))


@pytest.mark.sumo
@pytest.mark.timeout(180)
@pytest.mark.parametrize("backend", ["libsumo", "traci"])
def test_a_crafted_warm_state_is_refused_before_sumo_reads_it_and_rebuilt(
        tmp_path, monkeypatch, capfd, fifo, backend):
    monkeypatch.setenv("LANESIM_CACHE", str(tmp_path / "cache"))
    scenario = tmp_path / "warm.toml"
    scenario.write_text(WARM_SCENARIO)
    with LanesimEnv(scenario, ego_driver="sumo", backend=backend) as env:
        expected = kpi_row(env, 1)
        pool = env._traffic.warm_states
        state = pool.state_path(pool.slot(1))
        record = pool.folder / f"slot{pool.slot(1):04d}.json"
    craft_state(state, record, laughs_dtd("snapshot", fifo))
    capfd.readouterr()
    with LanesimEnv(scenario, ego_driver="sumo", backend=backend) as env:
        assert kpi_row(env, 1) == expected
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    assert err[0].startswith(f"lanesim: warning: {state}:"), err[0]
    assert "declares a DTD" in err[0] and "rebuilding this warm state" in err[0]
    assert not fifo.opened  # neither SUMO nor our check followed the DTD
    assert "<!DOCTYPE" not in state.read_text()
    assert json.loads(record.read_text())["sha256"] == hashlib.sha256(
        state.read_bytes()).hexdigest()


@pytest.mark.sumo
@pytest.mark.timeout(180)
def test_lanesim_warm_rebuilds_a_crafted_state_with_one_warning(tmp_path, monkeypatch,
                                                                 run_cli, fifo):
    monkeypatch.setenv("LANESIM_CACHE", str(tmp_path / "cache"))
    scenario = tmp_path / "warm.toml"
    scenario.write_text(WARM_SCENARIO)
    assert run_cli("warm", scenario).status == 0
    (state,) = (tmp_path / "cache").glob("warm_states/*/slot0000.xml")
    craft_state(state, state.with_suffix(".json"),
                f'<!DOCTYPE snapshot [<!ENTITY lol4 SYSTEM "{fifo.path}">]>\n')
    result = run_cli("warm", scenario)
    assert result.status == 0, result.err
    (line,) = result.err.splitlines()
    assert line.startswith(f"lanesim: warning: {state}:") and "declares a DTD" in line
    assert result.out.splitlines()[2].split()[1:3] == ["1", "1"]  # states, built now
    again = run_cli("warm", scenario)
    assert again.status == 0 and again.err == ""
    assert again.out.splitlines()[2].split()[1:3] == ["1", "0"]
    assert not fifo.opened


# --------------------------------------------------------------------------- absurd lengths


def _road_xml(nodes_x_m: list[float], length_attr: str = "") -> tuple[str, str]:
    """Inner plain XML (nodes, edges) of a straight 3-lane road through ``nodes_x_m``."""
    nodes = "".join(f'<node id="n{i}" x="{x:g}" y="0"/>' for i, x in enumerate(nodes_x_m))
    edges = "".join(f'<edge id="e{i}" from="n{i}" to="n{i + 1}" numLanes="3" speed="30"'
                    f"{length_attr}/>" for i in range(len(nodes_x_m) - 1))
    return nodes, edges


@pytest.fixture(scope="module")
def long_roads(tmp_path_factory) -> dict[str, Path]:
    """Built networks: a 2,000 km edge, a 1 km edge that says it is 1.4e12 m long, a
    route of two 150 km edges, and a 150 km road (long, but allowed)."""
    from tests.roads import build_road

    root = tmp_path_factory.mktemp("long")
    return {name: build_road(root / name, "r", *_road_xml(xs, attr))
            for name, xs, attr in [("2000km", [0, 2e6], ""),
                                   ("1.4e12", [0, 1000], ' length="1.4e12"'),
                                   ("300km", [0, 1.5e5, 3e5], ""), ("150km", [0, 1.5e5], "")]}


LONG = [("2000km", "lane 'e0_0' is 2,000 km long"),
        ("1.4e12", "lane 'e0_0' is 1,400,000,000 km long"),
        ("300km", "the route from edge 'e0' to 'e1' (2 edges) is 300 km long")]


@pytest.mark.sumo
@pytest.mark.timeout(120)
@pytest.mark.parametrize("road, said", LONG)
def test_net_check_refuses_absurd_edge_and_route_lengths(long_roads, run_cli, road, said):
    line = run_cli("net", "check", long_roads[road]).error_line()
    assert said in line and "at most 200 km" in line, line


@pytest.mark.sumo
@pytest.mark.timeout(120)
@pytest.mark.parametrize("road, said", LONG)
def test_a_scenario_on_an_absurdly_long_road_is_refused_at_load(long_roads, tmp_path, run_cli,
                                                               road, said):
    scenario = tmp_path / "long.toml"
    scenario.write_text(f'[network]\npath = "{long_roads[road]}"\n')
    out = tmp_path / "out"
    line = run_cli("--quiet", "run", scenario, "--out", out).error_line()
    assert said in line and "at most 200 km" in line, line
    assert not out.exists()
    with pytest.raises(LanesimError, match="at most 200 km"):
        LanesimEnv(scenario)


@pytest.mark.sumo
@pytest.mark.timeout(120)
def test_a_configured_ego_route_on_an_absurdly_long_road_is_refused_at_load(long_roads,
                                                                           tmp_path):
    scenario = tmp_path / "long.toml"
    scenario.write_text(f'[network]\npath = "{long_roads["300km"]}"\n'
                        '[ego]\nroute = ["e0", "e1"]\n')
    with pytest.raises(LanesimError, match="is 300 km long; lanesim takes roads of at most"):
        LanesimEnv(scenario)  # refused as the network loads, before its road is drawn


@pytest.mark.sumo
@pytest.mark.timeout(120)
def test_net_build_refuses_an_absurd_road_and_leaves_no_network(tmp_path, run_cli):
    folder = tmp_path / "r"
    folder.mkdir()
    nodes, edges = _road_xml([0, 1000], ' length="1.4e12"')
    (folder / "r.nod.xml").write_text(f"<nodes>{nodes}</nodes>")
    (folder / "r.edg.xml").write_text(f"<edges>{edges}</edges>")
    line = run_cli("net", "build", folder).error_line()
    assert f"{folder / 'r.net.xml'}: lane 'e0_0' is 1,400,000,000 km long" in line, line
    assert sorted(p.name for p in folder.iterdir()) == ["r.edg.xml", "r.nod.xml"]


@pytest.mark.sumo
@pytest.mark.timeout(120)
def test_a_long_road_within_the_limit_passes_net_check(long_roads, run_cli):
    result = run_cli("net", "check", long_roads["150km"])
    assert result.status == 0, result.err
    assert "usable route of 150000 m" in result.out
