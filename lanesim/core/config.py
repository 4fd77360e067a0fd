"""Typed, validated configuration tables.

Scenarios, batch specs, render and detection options, the road generator's
parameters and training configs are dataclasses whose fields carry their
rules (range, choices, a predicate, a one-line doc) in ``metadata``, declared
with :func:`option`. One set of checks serves both ways a config is made:

- :func:`build` turns a TOML table into such a dataclass and rejects unknown
  keys ("did you mean ...?"), wrong types, non-finite numbers (TOML's ``nan`` and
  ``inf``) and values the rules refuse, naming the file and the key;
- :func:`check`, called from ``__post_init__``, applies the same type checks and
  rules to a config built in Python, naming the config instead of a file.

Either way a mistake is a :class:`~lanesim.core.errors.LanesimError`, one line
``<where>: <key> = <value> is ... (<what is allowed>)``. A rule between fields
that a bound cannot say (a curve no tighter than the road is wide) is written
in the class's ``__post_init__`` after :func:`check`, raising :func:`not_allowed`.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import numbers
import reprlib
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from lanesim.core.errors import LanesimError

#: A field's bound: a number, or the name of another field of the same config.
Bound = float | str | None


def option(default: Any = dataclasses.MISSING, *, doc: str, min: Bound = None,
           max: Bound = None, choices: tuple | None = None, min_open: bool = False,
           max_open: bool = False, rule: tuple[Callable[[Any], bool], str] | None = None,
           default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its rules, which :func:`build` and :func:`check` apply.

    ``min`` and ``max`` bound a number, or every number in a list or table;
    ``min_open`` / ``max_open`` make them exclusive. A bound may name another field
    instead (``min="canny_low"``: at least that field's value). ``choices`` lists
    the allowed values. ``rule = (predicate, allowed)`` says what a range cannot
    (an odd number, three vertices or more): a value whose ``predicate(value)`` is
    false is refused with "<key> must be <allowed>".
    """
    meta = {"doc": doc, "min": min, "max": max, "choices": choices, "min_open": min_open,
            "max_open": max_open, "rule": rule}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def redefault(cls: type, name: str, default: Any, doc: str | None = None) -> Any:
    """Field ``name`` of config ``cls`` with another default (and doc), its rules kept:
    for a subclass that only changes a default."""
    (base,) = (f for f in dataclasses.fields(cls) if f.name == name)
    meta = dict(base.metadata)
    meta["doc"] = doc or meta["doc"]
    return dataclasses.field(default=default, metadata=meta)


def check(obj: Any, where: str) -> None:
    """Apply the :func:`option` rules of dataclass ``obj``'s fields, types included,
    as :func:`build` applies them to a TOML table; ``where`` names the config
    ('render options'). Call it from ``__post_init__``."""
    cls = type(obj)
    values = {f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)}
    hints = _hints(cls)
    for f in _checked_fields(cls):
        value, tp = values[f.name], hints[f.name]
        if dataclasses.is_dataclass(tp) and not isinstance(value, tp):  # a table is TOML's
            raise _bad(f"{where}::{f.name}", value, f"config of type {tp.__name__}")
        _convert(value, tp, f"{where}::{f.name}")
    _check_rules(cls, values, where, "")


def not_allowed(where: str, key: str, value: Any, allowed: str) -> LanesimError:
    """The error of a value a rule refuses: ``where: key = value is not allowed (...)``."""
    return LanesimError(where, f"{key} = {_shown(value)} is not allowed",
                        f"{key} must be {allowed}")


def _shown(value: Any) -> str:
    """``repr(value)``, long lists and tables cut short, so the error stays one short line."""
    shown = reprlib.Repr()
    shown.maxlist = shown.maxtuple = shown.maxdict = 8
    shown.maxstring = shown.maxother = 120
    return shown.repr(value)


#: Largest TOML file read: a scenario or batch spec is a few kB (100,000 seeds listed one
#: by one are under 1 MB); a bigger file is a mistake, and parsing it costs memory.
MAX_TOML_BYTES = 16 * 2**20


def read_toml(path: Path) -> dict:
    """Parse a TOML file; a syntax error names the file, line and column."""
    if not path.is_file():
        raise LanesimError(path, "no such file", "check the path")
    size = path.stat().st_size
    if size > MAX_TOML_BYTES:
        raise LanesimError(path, f"{size} bytes is too big for a TOML config",
                           f"a scenario or batch spec is at most {MAX_TOML_BYTES // 2**20} MiB")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise LanesimError(path, f"malformed TOML: {err}", "fix the TOML syntax") from None
    except UnicodeDecodeError:
        raise LanesimError(path, "not a text file", "a TOML file must be UTF-8 text") from None
    except (RecursionError, MemoryError):
        # tomllib parses nested arrays and inline tables recursively: thousands of
        # levels exhaust Python's stack before any syntax error is found.
        raise LanesimError(path, "malformed TOML: nested too deeply to parse",
                           "a config nests arrays and tables a few levels deep") from None


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        items = typing.get_args(tp)
        if items[-1:] != (Ellipsis,):
            return f"list of {len(items)} {_type_name(items[0])}"
        return f"list of {_type_name(items[0])}"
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
        items = typing.get_args(tp)
        fixed = items[-1:] != (Ellipsis,)
        if not isinstance(value, list | tuple) or (fixed and len(value) != len(items)):
            raise _bad(where, value, _type_name(tp))
        return tuple(_convert(v, items[i] if fixed else items[0], f"{where}[{i}]")
                     for i, v in enumerate(value))
    if origin in (dict, Mapping):
        key_t, val_t = typing.get_args(tp)
        if not isinstance(value, Mapping):
            raise _bad(where, value, "table")
        return {str(k): _convert(v, val_t, f"{where}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):  # built in Python: checked when it was made
            return value
        if not isinstance(value, dict):
            raise _bad(where, value, "table")
        return build(tp, value, where)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise _bad(where, value, "number")
        if not math.isfinite(value):  # nan passes every range check: nan < min is false
            raise _bad(where, value, "finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise _bad(where, value, "whole number")
        return int(value)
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
    return LanesimError(file or where, f"{key or where} = {_shown(value)} is not a {expected}",
                        f"{key or where} must be a {expected}")


def build(cls: type, table: dict, where: str) -> Any:
    """Make dataclass ``cls`` from a TOML table. ``where`` is 'FILE::section'."""
    file, _, section = where.partition("::")
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in table if k not in fields]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(key, list(fields), n=1)
        hint = f"did you mean '{close[0]}'?" if close else f"allowed: {', '.join(fields)}"
        raise LanesimError(file, f"unknown key '{_join(section, key)}'", hint)
    values, defaults = {}, {}
    for name, f in fields.items():
        if name in table:
            values[name] = _convert(table[name], hints[name], f"{file}::{_join(section, name)}")
        elif f.default is not dataclasses.MISSING:
            defaults[name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            defaults[name] = f.default_factory()
        else:
            raise LanesimError(file, f"missing key '{_join(section, name)}'",
                               f.metadata.get("doc", ""))
    # Defaults too: a bound naming another field relates a given value to a default one.
    _check_rules(cls, {**defaults, **values}, file, section)
    return cls(**values)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


@functools.cache
def _checked_fields(cls: type) -> tuple[dataclasses.Field, ...]:
    return tuple(f for f in dataclasses.fields(cls) if "doc" in f.metadata)


def _check_rules(cls: type, values: Mapping[str, Any], file: str, section: str) -> None:
    """The rules of ``cls``'s :func:`option` fields, on every field's value in ``values``."""
    for f in _checked_fields(cls):
        meta, value, key = f.metadata, values[f.name], _join(section, f.name)
        choices, rule = meta["choices"], meta["rule"]
        if choices is not None and value not in choices:
            raise LanesimError(file, f"{key} = {_shown(value)} is not allowed",
                               f"choose one of {', '.join(map(repr, choices))}")
        if rule is not None and not rule[0](value):
            raise not_allowed(file, key, value, rule[1])
        lo, hi = _bound(meta["min"], values, section), _bound(meta["max"], values, section)
        for at, number in _numbers(value, key) if lo or hi else ():
            below = lo is not None and (number < lo[0] or meta["min_open"] and number == lo[0])
            above = hi is not None and (number > hi[0] or meta["max_open"] and number == hi[0])
            if below or above:
                allowed = [f"{'>' if meta['min_open'] else '>='} {lo[1]}"] if lo else []
                allowed += [f"{'<' if meta['max_open'] else '<='} {hi[1]}"] if hi else []
                raise LanesimError(file, f"{at} = {number!r} is out of range",
                                   f"{key} must be {' and '.join(allowed)}")


def _bound(bound: Bound, values: Mapping[str, Any], section: str) -> tuple[float, str] | None:
    """(value, how the hint shows it) of a bound: a number, or another field's value."""
    if bound is None:
        return None
    if isinstance(bound, str):
        return values[bound], f"{_join(section, bound)} ({values[bound]:g})"
    return bound, f"{bound:g}"


def _numbers(value: Any, key: str) -> list[tuple[str, float]]:
    """(key, number) of a number, or of every number in a list or table, nested."""
    if isinstance(value, bool):
        return []
    if isinstance(value, numbers.Real):
        return [(key, value)]
    if isinstance(value, list | tuple):
        return [n for i, v in enumerate(value) for n in _numbers(v, f"{key}[{i}]")]
    if isinstance(value, Mapping):
        return [n for k, v in value.items() for n in _numbers(v, f"{key}.{k}")]
    return []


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
