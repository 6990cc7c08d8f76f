"""The registry: the only place in trackan that maps a controller's name to what it is
(`CONTROLLERS`: name → `trackan.control._spec.ControllerSpec`), and the lookups every other part
asks it through."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from trackan.control import aitsm, ardupilot_wrc, pid, smc
from trackan.control._gains import gains_from_mapping
from trackan.control._spec import ControllerSpec, Step
from trackan.errors import ConfigError

__all__ = ["CONTROLLERS", "coerce_gains", "design_gains", "make_step", "spec", "spec_of"]

#: name → spec, the registry.
CONTROLLERS: Mapping[str, ControllerSpec] = MappingProxyType({
    s.name: s for s in (aitsm.SPEC, smc.SPEC, pid.SPEC, ardupilot_wrc.SPEC)
})


def spec(name: str) -> ControllerSpec:
    """The spec of a registered controller; a `ConfigError` listing the known ones if none."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ConfigError(f"unknown controller {name!r}; choose from {list(CONTROLLERS)}"
                          ) from None


def spec_of(gains: Any) -> ControllerSpec:
    """The spec whose gains class ``gains`` is an instance of."""
    for s in CONTROLLERS.values():
        if type(gains) is s.gains:
            return s
    raise ConfigError(f"{type(gains).__name__} is not the gains class of a registered "
                      f"controller ({', '.join(CONTROLLERS)})")


def coerce_gains(name: str, g: Any, where: str | None = None) -> Any:
    """``g`` as the gains of controller ``name``: None → its defaults, a mapping → checked
    fields, an instance → itself."""
    sp = spec(name)
    if g is None:
        return sp.gains()
    if isinstance(g, sp.gains):
        return g
    if isinstance(g, Mapping):
        return gains_from_mapping(sp.gains, g, where=where or f"gains[{name!r}]")
    raise ConfigError(f"gains[{name!r}] must be a {sp.gains.__name__} or a mapping, got "
                      f"{type(g).__name__}")


def design_gains(name: str, m: float, n: float, dt: float) -> tuple[Any, str]:
    """Gains of controller ``name`` that suit the drive (m, n) at period ``dt`` and the rule
    that made them (`ControllerSpec.design`); the defaults, said so, for a controller
    without one."""
    sp = spec(name)
    if sp.design is None:
        return sp.gains(), "the defaults (no design rule)"
    return sp.design(m, n, dt)


def make_step(gains: Any, dt: float, u_max: float = 24.0) -> Step:
    """The plain-Python step object of a gain set."""
    return spec_of(gains).step(gains, dt, u_max)
