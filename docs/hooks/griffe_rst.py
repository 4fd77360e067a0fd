"""A Griffe extension: the reST that lanesim's docstrings use, as the Markdown mkdocstrings renders.

lanesim's docstrings are read in two places: ``--help`` (``lanesim.cli.plain_text``
strips their markup) and this site. They are written in the reST habits of the
Python world — ``:class:`~lanesim.x.Y```, simple tables framed by ``===`` rules,
``text::`` before a literal block — which Markdown would show as stray colons and
one run-on paragraph. Before mkdocstrings renders a docstring this extension
rewrites those three constructs:

- a role becomes an *optional* cross-reference (mkdocs-autorefs): a link where the
  object has a page, plain code where it has none, never a broken-link warning;
- a simple table becomes a Markdown table (a row whose first cell is blank
  continues the row above, as in reST);
- ``text::`` becomes ``text:`` (the indented block after it is already code).

Loaded by mkdocstrings (``extensions:`` in ``mkdocs.yml``); nothing in lanesim imports it.
"""

from __future__ import annotations

import html
import re

import griffe

ROLE = re.compile(r":(?:mod|class|func|meth|attr|data|exc|obj|const|role):`(~?)([^`]+)`")
RULE = re.compile(r"^(\s*)(=+)((?: +=+)+)\s*$")


class ReSTDocstrings(griffe.Extension):
    """Rewrite every docstring's roles, simple tables and ``::`` once the tree is loaded."""

    def on_object(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.is_alias or obj.docstring is None:
            return
        obj.docstring.value = rest_to_markdown(obj.docstring.value, scopes(obj))


def scopes(obj: griffe.Object) -> tuple[str, ...]:
    """Where a bare name in ``obj``'s docstring may live: its class, then its module."""
    found = []
    if obj.is_class:
        found.append(obj.path)
    elif obj.parent is not None and obj.parent.is_class:
        found.append(obj.parent.path)
    found.append(obj.path if obj.is_module else obj.module.path)
    return tuple(dict.fromkeys(found))


def rest_to_markdown(text: str, scope: tuple[str, ...] = ()) -> str:
    """``text`` with reST roles, simple tables and ``::`` markers as Markdown."""
    text = ROLE.sub(lambda m: _reference(m.group(2), bool(m.group(1)), scope), text)
    text = _tables(text.split("\n"))
    return re.sub(r"(\S)::$", r"\1:", re.sub(r"^\s*::$", "", text, flags=re.M), flags=re.M)


def _reference(target: str, short: bool, scope: tuple[str, ...]) -> str:
    target = target.strip().removesuffix("()")
    shown = target.rsplit(".", 1)[-1] if short else target
    if target.startswith("lanesim"):
        candidates = [target]
    else:
        candidates = [f"{where}.{target}" for where in scope] or [target]
    attrs = f'identifier="{html.escape(candidates[0])}"'
    if len(candidates) > 1:
        attrs += f' slug="{html.escape(candidates[1])}"'
    return f"<autoref {attrs} optional><code>{html.escape(shown)}</code></autoref>"


def _tables(lines: list[str]) -> str:
    out: list[str] = []
    i = 0
    while i < len(lines):
        rule = RULE.match(lines[i])
        end = _table_end(lines, i) if rule else None
        if end is None:
            out.append(lines[i])
            i += 1
            continue
        out += ["", *_markdown_table(lines[i:end + 1], _columns(lines[i])), ""]
        i = end + 1
    return "\n".join(out)


def _table_end(lines: list[str], start: int) -> int | None:
    """Index of the rule that closes the simple table opened at ``start``, if any."""
    for j in range(start + 1, len(lines)):
        if RULE.match(lines[j]):
            if j == start + 2 and _closes_later(lines, j):
                continue  # the rule under a one-line header: the rows follow
            return j
        if not lines[j].strip():
            return None
    return None


def _closes_later(lines: list[str], rule: int) -> bool:
    """Whether another rule follows ``rule`` before a blank line (so ``rule`` is a header's)."""
    for line in lines[rule + 1:]:
        if not line.strip():
            return False
        if RULE.match(line):
            return True
    return False


def _columns(rule: str) -> list[tuple[int, int]]:
    return [(m.start(), m.end()) for m in re.finditer(r"=+", rule)]


def _markdown_table(block: list[str], cols: list[tuple[int, int]]) -> list[str]:
    rule_rows = [k for k, line in enumerate(block) if RULE.match(line)]
    header: list[str] = [""] * len(cols)
    body_start = 1
    if len(rule_rows) == 3:  # top rule, header, header rule, rows, bottom rule
        header = _cells(block[1], cols)
        body_start = rule_rows[1] + 1
    rows: list[list[str]] = []
    for line in block[body_start:-1]:
        cells = _cells(line, cols)
        if rows and not cells[0]:
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells, strict=True)]
        else:
            rows.append(cells)
    table = [header, ["---"] * len(cols), *rows]
    return ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in table]


def _cells(line: str, cols: list[tuple[int, int]]) -> list[str]:
    cells = []
    for k, (start, _) in enumerate(cols):
        stop = cols[k + 1][0] if k + 1 < len(cols) else None
        cells.append(line[start:stop].strip())
    return cells
