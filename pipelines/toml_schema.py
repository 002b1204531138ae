"""TOML tables into frozen dataclasses, checked once: the loader under the scenario files.

:func:`build` turns a parsed table into a dataclass (nested tables into nested dataclasses, an
array of tables into a tuple of them, keyed ``prefix.key[i]``), refusing unknown keys and wrong
types with one line that names the key, the value and what was expected, then calls the
dataclass's ``check(prefix)`` for its ranges; :func:`to_plain` is the inverse. A field whose
TOML key is not a Python name (``class``) says so in its metadata: ``field(metadata={"toml":
"class"})``. A union type (``float | tuple[float, float]``) takes the first alternative that
fits. The ``check_*`` helpers raise in the same style.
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


def _alternatives(tp) -> tuple:
    """A union's types, None left out (an optional field is given or absent, never null in TOML)."""
    return tuple(a for a in typing.get_args(tp) if a is not type(None))


def _type_name(tp) -> str:
    if isinstance(tp, types.UnionType):
        return " or ".join(_type_name(a) for a in _alternatives(tp))
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        inner = _type_name(args[0])
        return f"a list of {inner}s" if len(args) == 2 and args[1] is Ellipsis else f"a list of {len(args)} {inner}s"
    return {float: "number", int: "integer", str: "string", bool: "boolean (true/false)"}.get(tp, str(tp))


def _convert(key: str, value, tp):
    if isinstance(tp, types.UnionType):
        options = _alternatives(tp)
        if len(options) == 1:
            return _convert(key, value, options[0])
        for option in options:
            if not dataclasses.is_dataclass(option):
                try:
                    return _convert(key, value, option)
                except ValueError:
                    continue
        fail(key, value, _type_name(tp))
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            fail(key, value, _type_name(tp))
        if not (len(args) == 2 and args[1] is Ellipsis) and len(value) != len(args):
            fail(key, value, _type_name(tp))
        if dataclasses.is_dataclass(args[0]):  # an array of tables: each names its place
            return tuple(_convert(f"{key}[{i}]", v, args[0]) for i, v in enumerate(value))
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
            fail(key, value, f"a table with keys {', '.join(toml_key(f) for f in dataclasses.fields(tp))}")
        return build(tp, value, key)
    raise TypeError(f"schema: unsupported type {tp!r} for {key}")  # a schema bug, not input


def toml_key(f: dataclasses.Field) -> str:
    """The TOML key of a dataclass field (its name, unless its metadata says otherwise)."""
    return f.metadata.get("toml", f.name)


def build(cls, table: dict, prefix: str):
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    keys = [toml_key(f) for f in fields]
    for key in table:
        if key not in keys:
            where = f"{prefix}.{key}" if prefix else key
            raise ValueError(f"{where}: unknown key; valid keys{' in [' + prefix + ']' if prefix else ''}: "
                             f"{', '.join(keys)}")
    kwargs = {}
    for f, key in zip(fields, keys):
        if key in table:
            kwargs[f.name] = _convert(f"{prefix}.{key}" if prefix else key, table[key], hints[f.name])
    obj = cls(**kwargs)
    obj.check(prefix)
    return obj


def to_plain(value):
    """Plain data: dataclasses as dicts, tuples as lists."""
    if dataclasses.is_dataclass(value):
        return {toml_key(f): to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [to_plain(x) for x in value]
    return value
