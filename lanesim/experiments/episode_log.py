"""``episodes.csv``: the file a run or a batch appends its KPI rows to.

Rows are appended as each episode finishes, each batch of rows in one write and
fsynced (:func:`~lanesim.core.atomic.append_whole`), so a crash or a full disk loses
nothing that finished and leaves no part of a row; a file written with other
columns is refused rather than mixed. Reading is strict: a row with too few or too
many fields, a key that is not a whole number, a KPI that is not a number, bytes
that are not UTF-8 or a quote that never closes are one error naming the file and
the line, never a row counted with holes.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from lanesim.core.atomic import append_whole, atomic_open, write_error
from lanesim.core.errors import LanesimError
from lanesim.env.episode import COLUMN_SET, COLUMNS, KEY_COLUMNS, row_key

#: Columns that hold words; every other column holds a number or nothing.
TEXT_COLUMNS = frozenset({"scenario", "agent", "reason", "safety", "sumo_version",
                          "lanesim_version", "message"})
#: Columns that hold a whole number (the key's seed and episode in every row).
WHOLE_COLUMNS = ("seed", "episode", "ego")
_HINT = ("a row cut short, e.g. by a full disk or an editor? fix or delete that line; "
         "'lanesim batch' drops a half-written last line when it resumes")


def read_checked(path: Path) -> list[dict[str, str]]:
    """The rows of an episodes.csv, each checked; a bad one is a LanesimError at its line.

    Columns other than this lanesim's (an older file) are read as they are; the key
    columns and ``reason`` must be there.
    """
    try:
        data = path.read_bytes()
    except OSError as err:
        raise LanesimError(path, f"cannot read: {err.strerror or err}",
                           "give the episodes.csv lanesim wrote") from None
    nul = data.find(b"\0")
    if nul >= 0:
        raise LanesimError(f"{path}:{_line_of(data, nul)}",
                           "a NUL byte: this is not a text CSV file",
                           "give the episodes.csv lanesim wrote")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise LanesimError(f"{path}:{_line_of(data, err.start)}",
                           f"bytes that are not UTF-8 text ({data[err.start:err.start + 1]!r} "
                           f"at byte {err.start})", "give the episodes.csv lanesim wrote") from None
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    start = 1
    try:
        header = next(reader, None)
        if header is None:
            return []
        missing = [c for c in (*KEY_COLUMNS, "reason") if c not in header]
        if missing:
            raise LanesimError(f"{path}:1", f"the header lacks {', '.join(missing)}",
                               "is this an episodes.csv written by lanesim?")
        rows = []
        start = reader.line_num + 1
        for fields in reader:
            line = start
            start = reader.line_num + 1
            if not fields:
                raise LanesimError(f"{path}:{line}", "an empty line", _HINT)
            if len(fields) != len(header):
                raise LanesimError(f"{path}:{line}", f"{len(fields)} fields, the header has "
                                   f"{len(header)}", _HINT)
            row = dict(zip(header, fields, strict=True))
            problem = _bad_value(row)
            if problem:
                raise LanesimError(f"{path}:{line}", problem, _HINT)
            rows.append(row)
    except csv.Error as err:
        what = ("a quoted field that never closes" if "end of data" in str(err)
                else f"malformed CSV ({err})")
        raise LanesimError(f"{path}:{start}", what, _HINT) from None
    return rows


def _line_of(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def _bad_value(row: dict[str, str]) -> str | None:
    """What is wrong with a row's values, or None."""
    for column in KEY_COLUMNS + ["reason"]:
        if not row[column].strip():
            return f"{column} is empty"
    for column in WHOLE_COLUMNS:
        value = row.get(column, "").strip()
        if value and not value.isdigit():
            return f"{column} = {row[column]!r} is not a whole number >= 0"
    for column, value in row.items():
        if column in TEXT_COLUMNS or column in WHOLE_COLUMNS or not value:
            continue
        try:
            number = float(value)
        except ValueError:
            return f"{column} = {value!r} is not a number"
        if math.isinf(number) and column != "min_ttc_s":
            return f"{column} = {value!r} is not a finite number"
    return None


class EpisodeLog:
    """``episodes.csv``: one row per finished episode, appended and flushed at once."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def rows(self) -> list[dict[str, str]]:
        """Every row, checked (:func:`read_checked`)."""
        if not self.path.exists():
            return []
        return read_checked(self.path)

    def done_keys(self, count_errors: bool = True) -> set[tuple]:
        """Keys of the rows written; without ``count_errors``, of those that did not fail.
        A file with other columns than this lanesim writes is refused (see
        :meth:`check_columns`): both resuming commands ask this first."""
        self.check_columns()
        return {row_key(r) for r in self.rows() if count_errors or r["reason"] != "error"}

    def check_columns(self) -> None:
        """Refuse to add to a file whose header is not :data:`COLUMNS` (written by a
        lanesim with other KPI or reward columns): appended rows would land under the
        wrong names."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return
        with self.path.open(newline="") as f:
            header = next(csv.reader(f), [])
        if header != COLUMNS:
            missing = [c for c in COLUMNS if c not in header]
            extra = [c for c in header if c not in COLUMN_SET]
            what = "; ".join(part for part in (
                f"lacks {', '.join(missing)}" if missing else "",
                f"has {', '.join(extra)}" if extra else "",
                "" if missing or extra else "orders them differently") if part)
            raise LanesimError(str(self.path), f"written with other columns ({what})",
                               "write to a fresh --out folder")

    def repair(self) -> int:
        """Cut a half-written last line (a kill mid-write); return the bytes dropped."""
        if not self.path.exists():
            return 0
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return 0
        keep = data.rfind(b"\n") + 1
        with self.path.open("r+b") as f:
            f.truncate(keep)
            f.flush()
            os.fsync(f.fileno())
        return len(data) - keep

    def drop(self, keys: set[tuple]) -> int:
        """Rewrite the file without the rows of ``keys`` (atomically); return how many went."""
        rows = self.rows()
        kept = [r for r in rows if row_key(r) not in keys]
        if len(kept) == len(rows):
            return 0
        with atomic_open(self.path, "w", newline="") as f:
            # These rows were read back from the file: a column an older lanesim wrote
            # and this one no longer has is left out of the rewrite, by name.
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows({k: r.get(k, "") for k in COLUMNS} for r in kept)
        return len(rows) - len(kept)

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        """Write ``rows`` (with the header if the file is new) in one write and fsync them,
        or write nothing: a failed write is cut back, and raised as one LanesimError
        (:func:`~lanesim.core.atomic.write_error`: 'disk full' when it is). A row with a
        column that is not in :data:`COLUMNS` raises ValueError before anything is written."""
        rows = list(rows)
        for row in rows:
            unknown = [key for key in row if key not in COLUMN_SET]
            if unknown:
                raise ValueError(f"episodes.csv has no column for {', '.join(unknown)} "
                                 "(add it to lanesim.env.episode.COLUMNS)")
        self.check_columns()
        new = not self.path.exists() or self.path.stat().st_size == 0
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=COLUMNS)
        if new:
            writer.writeheader()
        writer.writerows(rows)
        try:
            append_whole(self.path, text.getvalue().encode("utf-8"))
        except OSError as err:
            raise write_error(self.path, err, "no part of a row was written") from None

    def finished(self) -> int:
        """How many rows the file holds (lines after the header)."""
        try:
            with self.path.open("rb") as f:
                return max(0, sum(chunk.count(b"\n") for chunk in iter(
                    lambda: f.read(1 << 16), b"")) - 1)
        except OSError:
            return 0
