"""Nested frozen dataclass configs to and from plain dicts (JSON, checkpoints), and `key=value`
overrides addressed by dotted paths (`agent.behavior.horizon=10`)."""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from typing import Any


def to_dict(config) -> dict:
    """A nested dataclass as a JSON-able dict (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _is_dataclass_type(tp) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _convert(tp, value):
    """Shape a JSON value to the annotated type: nested dataclasses and tuples."""
    if _is_dataclass_type(tp) and isinstance(value, dict):
        return from_dict(tp, value)
    origin = typing.get_origin(tp)
    if origin in (tuple, typing.Union, types.UnionType) and isinstance(value, list):
        return tuple(value)  # tuple fields, and tuple members of unions (float | tuple | None)
    return value


def from_dict(cls, data: dict):
    """Rebuild dataclass `cls` from `to_dict` output; unknown keys are an error. A field `cls`
    lists in `RETIRED_FIELDS` (name -> the one value still honoured) is dropped when it holds
    that value, so that configs saved by earlier versions load, and is an error otherwise."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    retired = getattr(cls, "RETIRED_FIELDS", {})
    for name in set(data) & set(retired) - names:
        if data[name] != retired[name]:
            raise ValueError(
                f"{cls.__name__}.{name} = {data[name]!r} is no longer supported "
                f"(only {retired[name]!r}, which is now the only behaviour)"
            )
    data = {k: v for k, v in data.items() if k in names or k not in retired}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(sorted(unknown))}")
    return cls(**{k: _convert(hints[k], v) for k, v in data.items()})


def _parse_value(text: str, current: Any, path: str, words: tuple[str, ...] = ()):
    """`text` in the type of the current value (JSON syntax, bare strings allowed); `words`: a
    true/false field that also takes these words (a class's `BOOL_OR_WORD`, e.g. `compile`:
    true, false or "auto")."""
    if words:
        if text in words:
            return text
        current = False  # otherwise a bool, whatever word it holds now
    if isinstance(current, str):
        return text
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        if text.lower() in ("true", "false"):
            value = text.lower() == "true"
        elif text.lower() in ("none", "null"):
            value = None
        else:
            raise ValueError(f"--set {path}: cannot parse {text!r}") from None
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise ValueError(f"--set {path}: expected true or false, got {text!r}")
    elif isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"--set {path}: expected an integer, got {text!r}")
    elif isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"--set {path}: expected a number, got {text!r}")
        value = float(value)
    elif isinstance(current, tuple):
        if not isinstance(value, list):
            raise ValueError(f"--set {path}: expected a list like [1, 2], got {text!r}")
        value = tuple(value)
    return value


def apply_override(config, assignment: str):
    """`config` with one `dotted.path=value` changed (a new frozen instance)."""
    if "=" not in assignment:
        raise ValueError(f"--set expects key=value, got {assignment!r}")
    path, text = assignment.split("=", 1)
    keys = path.strip().split(".")

    def replace(obj, keys: list[str]):
        name = keys[0]
        if not dataclasses.is_dataclass(obj) or name not in {
            f.name for f in dataclasses.fields(obj)
        }:
            raise ValueError(f"--set: unknown config key {path!r}")
        current = getattr(obj, name)
        if len(keys) == 1:
            if dataclasses.is_dataclass(current):
                raise ValueError(f"--set: {path!r} is a group; set one of its fields")
            words = getattr(type(obj), "BOOL_OR_WORD", {}).get(name, ())
            new = _parse_value(text.strip(), current, path, words)
        else:
            new = replace(current, keys[1:])
        return dataclasses.replace(obj, **{name: new})

    return replace(config, keys)


def apply_overrides(config, assignments: list[str] | tuple[str, ...]):
    for assignment in assignments:
        config = apply_override(config, assignment)
    return config
