"""How a fractional power |x|^μ is evaluated: one table, compiled once, used everywhere.

Exponents are gains and can be swept, so a general path is kept (``exp(μ·log x)``), but exponents
that have a cheap exact form use it (Table 1's μ1 = 2.5 and μ3 = 0.25 do; see
docs/architecture.md, "The kernels"). The mode is chosen per gain set from μ's value.

The functions are numba-compiled (inlined into the replay kernels); the plain-Python step
objects of the controllers call the very same functions through their ``py_func``, so the
kernels and the oracle they are tested against evaluate one formula, written once.
"""

from __future__ import annotations

import math

from trackan._numba import njit

__all__ = ["POW_FORMS", "mode_of", "pow_cheap", "pow_general", "pow_mode", "pow_of"]

#: mode → (exponent, formula). Mode 0 is the general path ``exp(μ·log x)``.
POW_FORMS: dict[int, tuple[float, str]] = {
    1: (1.0, "x"),
    2: (2.0, "x*x"),
    3: (0.5, "sqrt(x)"),
    4: (0.25, "sqrt(sqrt(x))"),
    5: (2.5, "x*x*sqrt(x)"),
    6: (1.5, "x*sqrt(x)"),
    7: (0.75, "sqrt(x)*sqrt(sqrt(x))"),
    8: (3.0, "x*x*x"),
}


#: the exponents of modes 1, 2, … (the table above, in mode order)
_EXPONENTS: tuple[float, ...] = tuple(POW_FORMS[m][0] for m in range(1, len(POW_FORMS) + 1))


@njit(cache=True, inline="always", error_model="numpy")
def pow_mode(mu: float) -> int:  # pragma: no cover - compiled
    """The evaluation mode of exponent ``mu`` (`POW_FORMS`; 0 = general)."""
    for i in range(len(_EXPONENTS)):
        if mu == _EXPONENTS[i]:
            return i + 1
    return 0


@njit(cache=True, inline="always", error_model="numpy")
def pow_cheap(x: float, mode: int, pre: float) -> float:  # pragma: no cover - compiled
    """``x**μ`` for ``x >= 0`` by its cheap form (no libm call, so a kernel loop vectorises);
    mode 0 returns ``pre``, the general power computed beforehand by `pow_general`."""
    if mode == 1:
        return x
    if mode == 2:
        return x * x
    if mode == 3:
        return math.sqrt(x)
    if mode == 4:
        return math.sqrt(math.sqrt(x))
    if mode == 5:
        return x * x * math.sqrt(x)
    if mode == 6:
        return x * math.sqrt(x)
    if mode == 7:
        return math.sqrt(x) * math.sqrt(math.sqrt(x))
    if mode == 8:
        return x * x * x
    return pre


@njit(cache=True, inline="always", error_model="numpy")
def pow_general(x: float, mu: float) -> float:  # pragma: no cover - compiled
    """``x**mu`` for ``x >= 0``, ``mu > 0`` as ``exp(μ·log x)`` (0 at x = 0)."""
    if x > 0.0:
        return math.exp(mu * math.log(x))
    return 0.0


def pow_of(x: float, mu: float, mode: int) -> float:
    """``x**mu`` by mode, in plain Python (the oracle's path through the compiled table)."""
    pre = float(pow_general.py_func(x, mu)) if mode == 0 else 0.0
    return float(pow_cheap.py_func(x, mode, pre))


def mode_of(mu: float) -> int:
    """`pow_mode` in plain Python."""
    return int(pow_mode.py_func(mu))
