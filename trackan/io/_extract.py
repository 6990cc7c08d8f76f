"""Pulling one value out of a decoded message by a `SourcePath`."""

from __future__ import annotations

import operator
from typing import Any

from trackan.io.mapping import SourcePath

__all__ = ["FieldMissingError", "extract"]


class FieldMissingError(LookupError):
    """The message has no such field, index or name."""


def _get(obj: Any, name: str) -> Any:
    if isinstance(obj, dict):
        if name in obj:
            return obj[name]
        raise FieldMissingError(name)
    try:
        return getattr(obj, name)
    except AttributeError as err:
        raise FieldMissingError(name) from err


def extract(msg: Any, sp: SourcePath) -> float | None:
    """The value at ``sp`` in ``msg`` as a float, or None when this message does not carry it
    (a ``[name]`` filter on a scalar that does not match). Raises `FieldMissingError`."""
    obj = msg
    for f in sp.fields:
        obj = _get(obj, f)
    if sp.index is not None:
        try:
            return float(obj[sp.index])
        except (IndexError, TypeError) as err:
            raise FieldMissingError(f"[{sp.index}]") from err
    if sp.name is not None:
        names = _get(msg, "name")
        if isinstance(names, bytes | str):  # a scalar name field: filter messages
            nm = names.decode(errors="replace") if isinstance(names, bytes) else names
            return float(obj) if nm.rstrip("\x00") == sp.name else None
        try:
            i = names.index(sp.name) if isinstance(names, list) else list(names).index(sp.name)
        except ValueError:
            return None
        try:
            return float(obj[i])
        except (IndexError, TypeError) as err:
            raise FieldMissingError(f"[{sp.name}]") from err
    return float(obj)


def make_getter(sp: SourcePath) -> Any:
    """A fast accessor for ``sp`` on attribute-style messages (rosbags dataclasses): the field
    path through `operator.attrgetter`, a JointState-style name lookup cached while the names
    stay the same. Dict messages (JSON channels) go through `extract`."""
    path = operator.attrgetter(".".join(sp.fields))
    index, name = sp.index, sp.name
    cache: list[Any] = [None, -1]

    def get(msg: Any) -> float | None:
        if isinstance(msg, dict):
            return extract(msg, sp)
        try:
            obj = path(msg)
        except AttributeError as err:
            raise FieldMissingError(".".join(sp.fields)) from err
        if index is not None:
            try:
                return float(obj[index])
            except (IndexError, TypeError) as err:
                raise FieldMissingError(f"[{index}]") from err
        if name is not None:
            names = getattr(msg, "name", None)
            if names is None:
                raise FieldMissingError("name")
            if isinstance(names, bytes | str):
                return extract(msg, sp)
            if names is not cache[0] and names != cache[0]:
                cache[0] = names
                cache[1] = names.index(name) if name in names else -1
            i = cache[1]
            if i < 0:
                return None
            try:
                return float(obj[i])
            except (IndexError, TypeError) as err:
                raise FieldMissingError(f"[{name}]") from err
        return float(obj)

    return get
