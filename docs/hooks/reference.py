"""mkdocs hook: the reference pages' tables, generated from the code at build time.

Placeholders, each an HTML comment alone on a line, are replaced in any page's
Markdown before it is rendered:

``<!-- lanesim:keys MODULE.CLASS -->``
    a table of the config dataclass's keys — type, default, what is allowed and
    meaning — read from the :func:`lanesim.core.config.option` metadata of its
    fields (the same rules that check a scenario or spec).
``<!-- lanesim:scenario-rest -->``
    every table of a scenario (its sections and the tables nested in them) that
    the page has not placed with ``lanesim:keys``, each under its TOML name with
    its class docstring: a section added to :mod:`lanesim.core.scenario` shows
    up at once instead of going undocumented.
``<!-- lanesim:kpi-columns -->``
    the columns of an episode's KPI row, in the order ``episodes.csv`` has them.
``<!-- lanesim:cli -->``
    every ``lanesim`` command and sub-command with its ``--help``, from the very
    parser ``lanesim.cli.get_options`` builds.

A placeholder naming a class that does not exist fails the build.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import os
import re
import typing
from contextlib import contextmanager

from mkdocs.exceptions import PluginError

PLACEHOLDER = re.compile(r"^<!-- lanesim:(keys|cli|kpi-columns)\b(.*?)-->\s*$", re.M)
REST = re.compile(r"^<!-- lanesim:scenario-rest -->\s*$", re.M)
HELP_COLUMNS = "88"


def on_page_markdown(markdown: str, page, config, files) -> str:
    placed: set[type] = set()

    def replace(match: re.Match) -> str:
        kind, args = match.group(1), match.group(2).split()
        if kind == "cli":
            return cli_reference()
        if kind == "kpi-columns":
            from lanesim.env.episode import COLUMNS

            return ", ".join(f"`{c}`" for c in COLUMNS) + "\n"
        cls = _import(args[0])
        placed.add(cls)
        return keys_table(cls)

    markdown = PLACEHOLDER.sub(replace, markdown)
    return REST.sub(lambda _: scenario_rest(placed), markdown)


def _import(path: str) -> type:
    module, _, name = path.rpartition(".")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise PluginError(f"lanesim:keys {path}: no such config class ({err})") from None


def scenario_tables() -> dict[type, tuple[str, bool]]:
    """Every config class a scenario is made of → (its TOML name, whether an array of
    tables): the sections, then the tables nested in them."""
    from lanesim.core.scenario import _SECTIONS

    found: dict[type, tuple[str, bool]] = {}

    def visit(cls: type, name: str, array: bool) -> None:
        if cls in found:
            return
        found[cls] = (name, array)
        for field, tp in typing.get_type_hints(cls).items():
            for inner in (tp, *typing.get_args(tp)):
                if dataclasses.is_dataclass(inner):
                    visit(inner, f"{name}.{field}", inner is not tp)

    for section, cls in _SECTIONS.items():
        visit(cls, section, False)
    return found


def scenario_rest(placed: set[type]) -> str:
    """Every scenario table the page has not placed itself: its heading, docstring, keys.

    So a section added to the code appears on the page at once, described by its
    class docstring, until someone writes more about it."""
    out = []
    for cls, (name, array) in scenario_tables().items():
        if cls in placed:
            continue
        level = "##" if "." not in name else "###"
        out.append(f"{level} `{'[[' + name + ']]' if array else '[' + name + ']'}`\n")
        doc = inspect.getdoc(cls) or ""
        if doc and not doc.startswith(f"{cls.__name__}("):  # not the dataclass signature
            out.append(f"{plain_text(doc)}\n")
        out.append(keys_table(cls))
    return "\n".join(out)


# ---- config keys -------------------------------------------------------------------------


def keys_table(cls: type) -> str:
    """A Markdown table of ``cls``'s fields: key, type, default, allowed values, meaning.

    Keys are shown as written inside their TOML table (which the page's heading names)."""
    from lanesim.core.config import _type_name

    hints = typing.get_type_hints(cls)
    rows = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        cells = [f"`{f.name}`", _type_name(hints[f.name]), _default(f), _allowed(f.metadata),
                 plain_text(f.metadata.get("doc", ""))]
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(rows) + "\n"


def _default(f: dataclasses.Field) -> str:
    from lanesim.cli.scenario import _short
    from lanesim.core.config import to_table

    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "*required*"
    table = to_table(value)
    if isinstance(table, dict) and table and all(not isinstance(v, dict) for v in table.values()):
        return "see below"  # a nested table (traffic.window): its own keys are listed
    return f"`{_short(table)}`"


def _allowed(meta: typing.Mapping) -> str:
    parts = []
    if meta.get("choices"):
        parts.append(", ".join(f"`{c!r}`" for c in meta["choices"]))
    for bound, op, opened in (("min", "≥", "min_open"), ("max", "≤", "max_open")):
        value = meta.get(bound)
        if value is None:
            continue
        op = {"≥": ">", "≤": "<"}[op] if meta.get(opened) else op
        shown = f"`{value}`" if isinstance(value, str) else f"{value:g}"
        parts.append(f"{op} {shown}")
    if meta.get("rule"):
        parts.append(meta["rule"][1])
    return ", ".join(parts)


def plain_text(text: str) -> str:
    """A docstring's reST ``code`` and :role:`x` as Markdown code."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    return re.sub(r"``([^`]+)``", r"`\1`", text)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


# ---- the command line --------------------------------------------------------------------


def cli_reference() -> str:
    """Every command's ``--help``, in the order ``lanesim --help`` lists them."""
    out = []
    with _columns(HELP_COLUMNS):
        for name, parser, summary in _parsers():
            depth = name.count(" ")
            heading = "#" * min(2 + max(depth - 1, 0), 4)
            if depth:
                out.append(f"{heading} `{name}`\n")
            if summary:
                out.append(f"{summary[0].upper()}{summary[1:]}.\n")
            out.append(f"```text\n{parser.format_help().rstrip()}\n```\n")
    return "\n".join(out)


def _parsers() -> list[tuple[str, argparse.ArgumentParser, str]]:
    found: list[tuple[str, argparse.ArgumentParser, str]] = []

    def walk(parser: argparse.ArgumentParser, name: str, summary: str) -> None:
        found.append((name, parser, summary))
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                helps = {a.dest: a.help or "" for a in action._choices_actions}
                for child, child_parser in action.choices.items():
                    walk(child_parser, f"{name} {child}", helps.get(child, ""))

    walk(_root_parser(), "lanesim", "")
    return found


class _Built(Exception):
    """Carries the parser ``lanesim.cli.get_options`` built, instead of parsing."""


def _root_parser() -> argparse.ArgumentParser:
    """The very parser ``lanesim`` runs: ``get_options`` builds it; parsing is skipped."""
    from lanesim import cli

    def stop(parser, *args, **kwargs):
        raise _Built(parser)

    # parse_args goes through parse_known_args: the first parser asked to parse is the root.
    cli._Parser.parse_known_args = stop
    try:
        cli.get_options([])
    except _Built as built:
        return built.args[0]
    except SystemExit:
        pass
    finally:
        del cli._Parser.parse_known_args
    raise PluginError("lanesim.cli.get_options did not hand its parser to parse_known_args")


@contextmanager
def _columns(width: str):
    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = width
    try:
        yield
    finally:
        if before is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = before
