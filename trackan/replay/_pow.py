"""How a fractional power |x|^μ is evaluated, shared by the kernels and the reference loop.

Exponents are gains and can be swept, so a general path is kept (``exp(μ·log x)``), but exponents
that have a cheap exact form use it (Table 1's μ1 = 2.5 and μ3 = 0.25 do). The mode is chosen per
gain set from μ's value, so the numba kernels and the pure-Python reference evaluate the very same
formula for the same gains.
"""

from __future__ import annotations

import math

__all__ = ["POW_FORMS", "pow_mode", "pow_ref"]

#: mode → (exponent, description). Mode 0 is the general path.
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
_BY_EXP = {v[0]: k for k, v in POW_FORMS.items()}


def pow_mode(mu: float) -> int:
    """The evaluation mode for exponent ``mu`` (0 = general ``exp(μ·log x)``)."""
    return _BY_EXP.get(float(mu), 0)


def pow_ref(x: float, mu: float, mode: int) -> float:
    """``x**mu`` for ``x >= 0``, ``mu > 0`` by the given mode (plain Python)."""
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
    if x > 0.0:
        return math.exp(mu * math.log(x))
    return 0.0
