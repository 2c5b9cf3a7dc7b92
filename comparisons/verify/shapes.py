"""Whether a JSON document read back has the types a dataclass's fields declare: a received
results.json is held to the annotations of the typed results it claims to be, so a string
where a number belongs is one line naming the field, not a traceback when it is drawn."""

from __future__ import annotations

import dataclasses
import enum
import functools
import types
import typing
from typing import Any


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def fits(value: Any, hint: Any) -> bool:
    """Whether the JSON value `value` is of the annotation `hint` (a dataclass as an object
    of its fields, an enum as one of its values; what JSON cannot hold passes)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if origin in (typing.Union, types.UnionType):
        return any(fits(value, a) for a in args)
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint in (int, float):  # an integer past a float's range (10**400) is no number crashval wrote
        return (isinstance(value, (int, float) if hint is float else int) and not isinstance(value, bool)
                and not (isinstance(value, int) and abs(value) > 2**1023))
    if hint is str:
        return isinstance(value, str)
    if origin is dict:
        return isinstance(value, dict) and all(isinstance(k, str) and fits(v, args[1]) for k, v in value.items())
    if origin in (list, tuple):
        return isinstance(value, list) and all(fits(v, args[0]) for v in value)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return value in {m.value for m in hint}
    if dataclasses.is_dataclass(hint):
        return isinstance(value, dict) and mismatch(hint, value) is None
    return True


def mismatch(cls: type, doc: dict[str, Any], skip: tuple[str, ...] = ()) -> str | None:
    """The first field of `cls` in `doc` whose value is not of its declared type, with what
    it should be ("metrics: dict[str, float | None]"); None if every one fits."""
    for f in dataclasses.fields(cls):
        if f.name in doc and f.name not in skip and not fits(doc[f.name], _hints(cls)[f.name]):
            return f"{f.name}: {_name(_hints(cls)[f.name])}"
    return None


def _name(hint: Any) -> str:
    text = getattr(hint, "__name__", None) if not typing.get_args(hint) else None
    return text or str(hint).replace("typing.", "")
