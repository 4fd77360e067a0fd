"""The docs build's own code: the reference hook's tables and the reST → Markdown extension."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import sys
from pathlib import Path

import pytest

from lanesim.core.config import option

HOOKS = Path(__file__).resolve().parents[2] / "docs" / "hooks"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_hooks_{name}", HOOKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


reference = load("reference")
griffe_rst = load("griffe_rst")


@dataclasses.dataclass(frozen=True, kw_only=True)
class Sample:
    speed_mps: float = option(2.0, doc="how fast", min=0.0, max=5.0, max_open=True)
    mode: str = option("a", doc="which ``mode``", choices=("a", "b"))
    name: str = option(doc="required name")


def test_a_keys_table_has_every_field_its_default_and_what_is_allowed():
    lines = reference.keys_table(Sample).splitlines()
    assert lines[0] == "| key | type | default | allowed | meaning |"
    assert "| `speed_mps` | float | `2.0` | ≥ 0, < 5 | how fast |" in lines
    assert "| `mode` | str | `\"a\"` | `'a'`, `'b'` | which `mode` |" in lines
    assert "| `name` | str | *required* |  | required name |" in lines


def test_every_scenario_table_is_found_with_its_toml_name():
    from lanesim.core.scenario import TrafficConfig, VehicleTypeConfig, WindowConfig

    tables = reference.scenario_tables()
    assert tables[TrafficConfig] == ("traffic", False)
    assert tables[VehicleTypeConfig] == ("traffic.vehicle_types", True)
    assert tables[WindowConfig] == ("traffic.window", False)


def test_tables_the_page_does_not_place_are_appended_under_their_names():
    from lanesim.core.scenario import VehicleTypeConfig

    placed = set(reference.scenario_tables()) - {VehicleTypeConfig}
    rest = reference.scenario_rest(placed)
    assert rest.startswith("### `[[traffic.vehicle_types]]`")
    assert "| `share` |" in rest


def test_the_cli_reference_has_every_command_of_the_real_parser():
    text = reference.cli_reference()
    root = reference._root_parser()
    (commands,) = [a for a in root._actions if isinstance(a, argparse._SubParsersAction)]
    for name in commands.choices:
        assert f"## `lanesim {name}`" in text
    assert "### `lanesim net new`" in text
    assert "usage: lanesim train" in text


def test_a_placeholder_naming_no_class_fails_the_build():
    from mkdocs.exceptions import PluginError

    with pytest.raises(PluginError, match="no such config class"):
        reference._import("lanesim.core.scenario.NoSuchConfig")


def test_roles_become_optional_cross_references():
    text = griffe_rst.rest_to_markdown("see :class:`~lanesim.core.errors.LanesimError` and "
                                       ":func:`build`", ("lanesim.core.config",))
    assert ('<autoref identifier="lanesim.core.errors.LanesimError" optional>'
            "<code>LanesimError</code></autoref>") in text
    assert '<autoref identifier="lanesim.core.config.build" optional><code>build</code>' in text


def test_simple_tables_become_markdown_tables_with_continued_rows():
    rest = "\n".join([
        "Parts::",
        "",
        "=====  ==========",
        "key    content",
        "=====  ==========",
        "image  frames,",
        "       newest last",
        "ego    a vector",
        "=====  ==========",
    ])
    lines = griffe_rst.rest_to_markdown(rest).splitlines()
    assert lines[0] == "Parts:"
    assert "| key | content |" in lines
    assert "| image | frames, newest last |" in lines
    assert "| ego | a vector |" in lines


def test_a_table_without_header_gets_an_empty_one():
    rest = "\n".join(["=  ====", "0  LEFT", "1  IDLE", "=  ===="])
    lines = [line for line in griffe_rst.rest_to_markdown(rest).splitlines() if line]
    assert lines == ["|  |  |", "| --- | --- |", "| 0 | LEFT |", "| 1 | IDLE |"]
