"""Typed, validated configuration tables.

Scenarios, batch specs and training configs are frozen dataclasses whose fields
carry their rules (range, choices, one-line doc) in ``metadata``. :func:`build`
turns a TOML table into such a dataclass and rejects unknown keys, wrong types,
non-finite numbers (TOML's ``nan`` and ``inf``) and out-of-range values with a
:class:`~lanesim.errors.LanesimError` naming the file, the key and what is
allowed — a typo is never silently ignored.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from lanesim.errors import LanesimError


def option(default: Any = dataclasses.MISSING, *, doc: str, min: float | None = None,
           max: float | None = None, choices: tuple | None = None,
           min_open: bool = False, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with validation rules; ``min_open`` makes ``min`` exclusive."""
    meta = {"doc": doc, "min": min, "max": max, "choices": choices, "min_open": min_open}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def check_values(where: str, obj: Any, checks: list[tuple[str, bool, str]]) -> None:
    """Raise a LanesimError naming the first field of ``obj`` whose check failed.

    ``checks`` are (field, ok, what is allowed): the rules of configs built in
    Python (render options, augmentation, lane detection) rather than from TOML.
    """
    for name, ok, allowed in checks:
        if not ok:
            raise LanesimError(f"{where}: {name}", f"bad value {getattr(obj, name)!r}",
                               f"must be {allowed}")


def read_toml(path: Path) -> dict:
    """Parse a TOML file; a syntax error names the file, line and column."""
    if not path.is_file():
        raise LanesimError(path, "no such file", "check the path")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise LanesimError(path, f"malformed TOML: {err}", "fix the TOML syntax") from None
    except UnicodeDecodeError:
        raise LanesimError(path, "not a text file", "a TOML file must be UTF-8 text") from None


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    if origin is typing.Literal:
        return " or ".join(repr(a) for a in typing.get_args(tp))
    if dataclasses.is_dataclass(tp):
        return "table"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against type ``tp``; return it converted (list → tuple, int → float)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            try:
                return _convert(value, arg, where)
            except LanesimError:
                continue
        raise _bad(where, value, _type_name(tp))
    if origin is typing.Literal:
        if value in typing.get_args(tp):
            return value
        raise _bad(where, value, _type_name(tp))
    if origin is tuple:
        (item,) = typing.get_args(tp)[:1]
        if not isinstance(value, list):
            raise _bad(where, value, _type_name(tp))
        return tuple(_convert(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict:
        key_t, val_t = typing.get_args(tp)
        if not isinstance(value, dict):
            raise _bad(where, value, "table")
        return {str(k): _convert(v, val_t, f"{where}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise _bad(where, value, "table")
        return build(tp, value, where)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _bad(where, value, "number")
        if not math.isfinite(value):  # nan passes every range check: nan < min is false
            raise _bad(where, value, "finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _bad(where, value, "whole number")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _bad(where, value, "true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise _bad(where, value, "string")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {where}")


def _bad(where: str, value: Any, expected: str) -> LanesimError:
    file, _, key = where.partition("::")
    return LanesimError(file or where, f"{key or where} = {value!r} is not a {expected}",
                        f"{key or where} must be a {expected}")


def build(cls: type, table: dict, where: str) -> Any:
    """Make dataclass ``cls`` from a TOML table. ``where`` is 'FILE::section'."""
    file, _, section = where.partition("::")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in table if k not in fields]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, list(fields), n=1)
        hint = f"did you mean '{close[0]}'?" if close else f"allowed: {', '.join(fields)}"
        raise LanesimError(file, f"unknown key '{_join(section, key)}'", hint)
    values = {}
    for name, f in fields.items():
        key = _join(section, name)
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise LanesimError(file, f"missing key '{key}'", f.metadata.get("doc", ""))
            continue
        value = _convert(table[name], hints[name], f"{file}::{key}")
        _check_range(value, f, file, key)
        values[name] = value
    return cls(**values)


def _check_range(value: Any, f: dataclasses.Field, file: str, key: str) -> None:
    meta = f.metadata
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise LanesimError(file, f"{key} = {value!r} is not allowed",
                           f"choose one of {', '.join(map(repr, choices))}")
    if not isinstance(value, int | float) or isinstance(value, bool):
        return
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and (value < lo or (meta.get("min_open") and value == lo)):
        bound = f"> {lo:g}" if meta.get("min_open") else f">= {lo:g}"
        raise LanesimError(file, f"{key} = {value!r} is out of range", f"{key} must be {bound}")
    if hi is not None and value > hi:
        raise LanesimError(file, f"{key} = {value!r} is out of range", f"{key} must be <= {hi:g}")


def _join(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def to_table(obj: Any) -> Any:
    """A config dataclass as plain TOML/JSON-ready data (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_table(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_table(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_table(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj
