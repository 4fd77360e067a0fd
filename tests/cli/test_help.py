"""Every ``--help`` says what a flag does and its default, in plain text."""

from __future__ import annotations

import argparse

import pytest

from lanesim import cli


def all_parsers():
    parser = cli._Parser(prog="lanesim")
    sub = parser.add_subparsers(dest="command", parser_class=cli._Parser)
    for mod in cli._commands():
        mod.add_parser(sub)
    found = []

    def walk(p, name):
        found.append((name, p))
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for child, sp in action.choices.items():
                    walk(sp, f"{name} {child}")

    walk(parser, "lanesim")
    return found


PARSERS = all_parsers()


@pytest.mark.parametrize(("name", "parser"), PARSERS, ids=[n for n, _ in PARSERS])
def test_help_shows_defaults_and_no_rst(name, parser):
    text = parser.format_help()
    assert "``" not in text and ":mod:" not in text and ":class:" not in text, name
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction | argparse._HelpAction):
            continue
        assert action.help, f"{name} {action.option_strings or action.dest}: no help"
        default = action.default
        if action.option_strings and not (default is None or default is False
                                          or default == []):
            line = parser._get_formatter()._get_help_string(action) % {
                "default": default, "prog": parser.prog}
            assert "default" in line, f"{name} {action.option_strings}: default not shown"


def test_run_agent_help_lists_every_agent_form(run_cli):
    result = run_cli("run", "--help")
    assert result.status == 0
    flat = " ".join(result.out.split())
    for form in ("sumo", "keep_lane", "random", "dqn:CHECKPOINT", "python:MODULE:FACTORY"):
        assert form in flat
    assert "(default: sumo)" in flat and "(default: 1)" in flat


def test_version_names_lanesim_sumo_and_python(run_cli):
    import platform

    import lanesim

    result = run_cli("--version")
    assert result.status == 0
    assert result.out.strip() == (f"lanesim {lanesim.__version__} (SUMO 1.28.0, "
                                  f"Python {platform.python_version()})")
