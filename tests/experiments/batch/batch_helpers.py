"""Helpers for the batch tests: tiny specs written as TOML, reading rows back.

Episodes are tiny (10 s warm-up, 10 s driving, no image or sensor) so real SUMO,
real worker processes and real Ray stay within seconds. (A module of its own,
not conftest.py, so test files import it by an unambiguous name.)
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
TINY = {"episode": {"duration_s": 10}, "traffic": {"warmup_s": 10},
        "observation": {"image": False, "sensor": False}}


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    return repr(value)


def write_spec(path: Path, *, overrides: dict | None = None, **keys) -> Path:
    """A spec file from keyword values (TINY overrides unless others are given)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in keys.items()]
    lines.append("[overrides]")
    lines += [f"{section} = {toml_value(v)}" for section, v in (overrides or TINY).items()]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def read_rows(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "episodes.csv", dtype={"scenario": str, "agent": str,
                                                       "message": str})


def keys_of(frame: pd.DataFrame) -> list[tuple]:
    return sorted(zip(frame["scenario"], frame["agent"], frame["seed"], frame["episode"],
                      strict=True))


SMALL = {"scenarios": ["highway3/dense", "onramp/default"], "agents": ["sumo", "random"],
         "seeds": [0, 1, 2], "episodes": 1}
