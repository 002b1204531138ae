"""TOML tables into frozen dataclasses, checked once: the loader under the scenario files.

:func:`build` turns a parsed table into a dataclass (nested tables into nested dataclasses),
refusing unknown keys and wrong types with one line that names the key, the value and what was
expected, then calls the dataclass's ``check(prefix)`` for its ranges; :func:`to_plain` is the
inverse. The ``check_*`` helpers raise in the same style.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing


def fail(key: str, value, expected: str) -> None:
    raise ValueError(f"{key}: got {value!r}; expected {expected}")


def check_in(key: str, value, choices) -> None:
    if value not in choices:
        fail(key, value, f"one of {', '.join(map(str, choices))}")


def check_range(key: str, value, lo=None, hi=None, lo_open=False) -> None:
    ok = (math.isfinite(value) and (lo is None or (value > lo if lo_open else value >= lo))
          and (hi is None or value <= hi))
    if not ok:
        left = "-inf" if lo is None else f"{lo}"
        fail(key, value, f"a number in {'(' if lo_open else '['}{left}, {hi if hi is not None else 'inf'}]")


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        inner = _type_name(args[0])
        return f"a list of {inner}s" if len(args) == 2 and args[1] is Ellipsis else f"a list of {len(args)} {inner}s"
    return {float: "number", int: "integer", str: "string", bool: "boolean (true/false)"}.get(tp, str(tp))


def _convert(key: str, value, tp):
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            fail(key, value, _type_name(tp))
        if not (len(args) == 2 and args[1] is Ellipsis) and len(value) != len(args):
            fail(key, value, _type_name(tp))
        return tuple(_convert(key, v, args[0]) for v in value)
    if tp is bool:
        if not isinstance(value, bool):
            fail(key, value, _type_name(tp))
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            fail(key, value, _type_name(tp))
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(key, value, _type_name(tp))
        return value
    if tp is str:
        if not isinstance(value, str):
            fail(key, value, _type_name(tp))
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            fail(key, value, f"a table with keys {', '.join(f.name for f in dataclasses.fields(tp))}")
        return build(tp, value, key)
    raise TypeError(f"schema: unsupported type {tp!r} for {key}")  # a schema bug, not input


def build(cls, table: dict, prefix: str):
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    for key in table:
        if key not in names:
            where = f"{prefix}.{key}" if prefix else key
            raise ValueError(f"{where}: unknown key; valid keys{' in [' + prefix + ']' if prefix else ''}: "
                             f"{', '.join(names)}")
    kwargs = {}
    for name in names:
        if name in table:
            tp = hints[name]
            if isinstance(tp, types.UnionType):
                tp = typing.get_args(tp)[0]
            kwargs[name] = _convert(f"{prefix}.{name}" if prefix else name, table[name], tp)
    obj = cls(**kwargs)
    obj.check(prefix)
    return obj


def to_plain(value):
    """Plain data: dataclasses as dicts, tuples as lists."""
    if dataclasses.is_dataclass(value):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [to_plain(x) for x in value]
    return value
