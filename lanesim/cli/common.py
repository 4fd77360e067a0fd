"""Small pieces the sub-commands share: argument checks, output folders, tables."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from lanesim.errors import LanesimError


def _whole_number(text: str, minimum: int, rule: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{text!r} {rule}")
    return value


def positive_int(text: str) -> int:
    return _whole_number(text, 1, "must be at least 1")


def non_negative_int(text: str) -> int:
    return _whole_number(text, 0, "must not be negative")


def output_folder(path: Path, where: str = "--out") -> Path:
    """Create the output folder only once everything else has been checked."""
    if path.exists() and not path.is_dir():
        raise LanesimError(where, f"{path} exists and is not a folder", "choose another --out")
    path.mkdir(parents=True, exist_ok=True)
    return path


def format_table(rows: Sequence[dict], columns: Sequence[str], floats: str = "{:.2f}") -> str:
    """A plain-text table a person can read in a terminal."""
    def cell(value) -> str:
        return floats.format(value) if isinstance(value, float) else str(value)

    body = [[cell(r.get(c, "")) for c in columns] for r in rows]
    widths = [max(len(c), *(len(b[i]) for b in body)) if body else len(c)
              for i, c in enumerate(columns)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.rjust(w) for v, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(lines)
