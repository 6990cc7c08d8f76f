"""Shared machinery of the gain dataclasses: checked construction from mappings and tables."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np
import pandas as pd

from trackan.errors import ConfigError

__all__ = ["Gains", "GainsBase", "check_finite", "gains_from_mapping", "gains_to_array"]


class Gains(Protocol):
    """What every gain dataclass provides (see `GainsBase`)."""

    NAME: ClassVar[str]
    VARIANTS: ClassVar[tuple[str, ...]]
    KERNEL_FIELDS: ClassVar[tuple[str, ...]]

    def to_dict(self) -> dict[str, Any]: ...

    def as_row(self) -> tuple[float, ...]: ...


class GainsBase:
    """Mixin of the gain dataclasses: ``KERNEL_FIELDS`` is the one place that orders a gain
    set's numbers for the kernels (numbers as they are, the variant as its index in
    ``VARIANTS``, booleans as 0/1); kernels look their columns up with `column`."""

    __slots__ = ()
    NAME: ClassVar[str]
    VARIANTS: ClassVar[tuple[str, ...]] = ()
    KERNEL_FIELDS: ClassVar[tuple[str, ...]]

    def to_dict(self) -> dict[str, Any]:
        """Field name → value, as gain files and sweep tables use."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    def as_row(self) -> tuple[float, ...]:
        """The kernels' numeric row, in the order of ``KERNEL_FIELDS``."""
        out = []
        for name in self.KERNEL_FIELDS:
            v = getattr(self, name)
            out.append(float(self.VARIANTS.index(v)) if isinstance(v, str) else float(v))
        return tuple(out)

    @classmethod
    def column(cls, name: str) -> int:
        """The kernel column of field ``name``."""
        return cls.KERNEL_FIELDS.index(name)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Every field, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]


G = TypeVar("G")


def _fields(cls: type) -> dict[str, dataclasses.Field[Any]]:
    return {f.name: f for f in dataclasses.fields(cls)}


def gains_from_mapping(cls: type[G], values: Mapping[str, Any], where: str = "gains") -> G:
    """Build ``cls`` from a mapping, rejecting unknown keys and non-numeric values by name."""
    fields = _fields(cls)
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)} for {cls.__name__}; "
            f"known: {', '.join(fields)}"
        )
    kwargs: dict[str, Any] = {}
    for k, v in values.items():
        want = fields[k].type
        if want in ("str", str):
            if not isinstance(v, str):
                raise ConfigError(f"{where}: {k} must be a string, got {v!r}")
            kwargs[k] = v
        elif want in ("bool", bool):
            numeric = isinstance(v, int | float | np.integer | np.floating)
            if isinstance(v, bool | np.bool_) or (numeric and float(v) in (0.0, 1.0)):
                kwargs[k] = bool(v)
            else:
                raise ConfigError(f"{where}: {k} must be true or false, got {v!r}")
        else:
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise ConfigError(f"{where}: {k} must be a number, got {v!r}")
            kwargs[k] = float(v)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as err:
        raise ConfigError(f"{where}: {err}") from err


def check_finite(obj: object, names: tuple[str, ...]) -> None:
    """Raise ConfigError naming the first non-finite numeric field."""
    for n in names:
        v = getattr(obj, n)
        if not math.isfinite(v):
            raise ConfigError(f"{type(obj).__name__}.{n} must be finite, got {v!r}")


def gains_to_array(cls: type[Any], table: pd.DataFrame | None, gains: list[Any] | None = None
                   ) -> tuple[np.ndarray, list[Any]]:
    """Turn a table of gain sets (columns = field names) into the kernels' float64 matrix.

    Absent columns take the defaults. Each row is validated by building the dataclass, so a bad
    value is reported with its row number. Returns (matrix, list of dataclass instances). The
    matrix columns are ``cls.KERNEL_FIELDS`` (`GainsBase.as_row`).
    """
    if gains is None:
        if table is None:
            raise ConfigError("either a gains table or a list of gain sets is needed")
        fields = _fields(cls)
        unknown = [c for c in table.columns if c not in fields]
        if unknown:
            raise ConfigError(
                f"gains table: unknown column(s) {', '.join(map(str, unknown))} for "
                f"{cls.__name__}; known: {', '.join(fields)}"
            )
        recs = table.to_dict(orient="records")
        gains = []
        for i, rec in enumerate(recs):
            clean = {str(k): (v.item() if isinstance(v, np.generic) else v) for k, v in rec.items()}
            gains.append(gains_from_mapping(cls, clean, where=f"gains table row {i}"))
    mat = np.array([g.as_row() for g in gains], dtype=np.float64).reshape(len(gains), -1)
    return mat, gains
