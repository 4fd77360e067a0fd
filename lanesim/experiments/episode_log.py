"""``episodes.csv``: the file a run or a batch appends its KPI rows to.

Rows are appended and flushed as each episode finishes, so a crash loses nothing
that finished; a file written with other columns is refused rather than mixed.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from lanesim.core.atomic import atomic_open
from lanesim.core.errors import LanesimError
from lanesim.env.episode import COLUMN_SET, COLUMNS, row_key


class EpisodeLog:
    """``episodes.csv``: one row per finished episode, appended and flushed at once."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def rows(self) -> list[dict[str, str]]:
        if not self.path.exists():
            return []
        with self.path.open(newline="") as f:
            return list(csv.DictReader(f))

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
        """Write ``rows`` and flush them to disk; a row with a column that is not in
        :data:`COLUMNS` raises ValueError before anything is written."""
        rows = list(rows)
        for row in rows:
            unknown = [key for key in row if key not in COLUMN_SET]
            if unknown:
                raise ValueError(f"episodes.csv has no column for {', '.join(unknown)} "
                                 "(add it to lanesim.env.episode.COLUMNS)")
        self.check_columns()
        new = not self.path.exists() or self.path.stat().st_size == 0
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=COLUMNS)
            if new:
                writer.writeheader()
            for row in rows:
                writer.writerow(row)
            f.flush()
            os.fsync(f.fileno())
