"""Pulling one value out of a decoded message by a `SourcePath`."""

from __future__ import annotations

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
