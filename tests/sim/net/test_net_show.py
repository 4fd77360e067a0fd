"""``lanesim net show``: a headless picture of any network, and its bad-input errors."""

from __future__ import annotations

import cv2
import pytest

from lanesim.observe.network_map import interesting_nodes
from lanesim.sim.network import RoadNetwork


def route_red_pixels(png) -> int:
    image = cv2.imread(str(png))[:, :, ::-1].astype(int)  # RGB
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(((r > 95) & (r - g > 35) & (r - b > 30)).sum())


@pytest.mark.parametrize("net", ["highway3", "onramp"])
def test_net_show_draws_a_bundled_road(run_cli, tmp_path, net):
    out = tmp_path / "pics" / f"{net}.png"  # the folder is made
    result = run_cli("net", "show", net, "--out", out)
    assert result.status == 0, result.err
    assert f"wrote {out}" in result.out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = cv2.imread(str(out))
    assert image.shape[0] > 500 and image.shape[1] > 1000
    assert route_red_pixels(out) > 5000  # the ego route is highlighted
    assert not list(out.parent.glob(".*"))  # no temporary file left behind


@pytest.mark.sumo
def test_net_show_of_a_road_made_with_net_new(run_cli, tmp_path):
    road = tmp_path / "mine"
    assert run_cli("net", "new", "highway", "--lanes", "2", "--length-m", "1500",
                   "--curve-radius-m", "400", "--out", road).status == 0
    out = tmp_path / "mine.png"
    assert run_cli("net", "show", road / "mine.net.xml", "--out", out).status == 0
    assert route_red_pixels(out) > 2000


def test_detail_panels_go_where_lanes_or_roads_join(lane_drop_net, straight_net):
    # The lane drop's junction is worth a zoom; a plain straight road has none.
    assert interesting_nodes(RoadNetwork(lane_drop_net)) == ["n1"]
    assert interesting_nodes(RoadNetwork(straight_net)) == []


@pytest.mark.parametrize(("out", "message"), [("net.jpg", "not a .png file"),
                                              (".", "is a folder")])
def test_net_show_bad_out_is_one_line(run_cli, tmp_path, out, message):
    result = run_cli("net", "show", "highway3", "--out", tmp_path / out)
    assert result.status == 2
    assert message in result.error_line()
