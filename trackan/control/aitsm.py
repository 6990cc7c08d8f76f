"""Adaptive integral terminal sliding mode controller (paper eqs 21–31, CONTROLLERS.md §3)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

from trackan.control._gains import check_finite
from trackan.errors import ConfigError
from trackan.model.drive import M0, N0

__all__ = ["TABLE1_ASSUMPTIONS", "AITSMGains"]

#: What the Table 1 defaults assume beyond the paper.
TABLE1_ASSUMPTIONS: dict[str, str] = {
    "xi2": "the paper gives no ξ2; trackan assumes ξ2 = 5",
    "d0_d1_init": "the paper gives no D̂0(0), D̂1(0); trackan starts both at 0",
    "bounds": "projection bounds λ̂ ∈ [0.1, 1000], D̂ ∈ [0, 1e4] are trackan's, not the paper's",
}


@dataclass(frozen=True, slots=True)
class AITSMGains:
    """AITSM gains; defaults are the paper's Table 1 (ξ2 = 5 assumed, see TABLE1_ASSUMPTIONS).

    Law (``variant="corrected"``, default)::

        e = ω − ω_d;  ė_I = k1|e|^μ1 sgn e + k2|e|^μ2 sgn e;  s = e + λ̂ e_I,  e_I(0) = −e(0)/λ̂(0)
        u = n0 ω + m0 (dω_d/dt − λ̂ ė_I − d̂ sgn s − ξ1 s − ξ2 |s|^μ3 sgn s),  d̂ = D̂0 + D̂1 |ω|

    ``variant="paper"`` is eq 23–26 as printed:
    ``u = n0 ω + m0 ω_d − m0 λ̂ ė_I + d̂ sgn e − ξ1 s − ξ2 |s|^μ3 sgn s``.
    Adaptation with dead zones (eqs 27–31), projected onto ``λ̂ ∈ [lambda_min, lambda_max]``,
    ``D̂0, D̂1 ∈ [0, d_max]``.
    """

    k1: float = 20.0
    k2: float = 20.0
    lambda0: float = 20.0
    eta0: float = 300.0
    eta1: float = 60.0
    eta2: float = 300.0
    mu1: float = 2.5
    mu2: float = 0.4
    mu3: float = 0.25
    xi1: float = 80.0
    xi2: float = 5.0
    eps1: float = 2.3
    eps2: float = 0.002
    m0: float = M0
    n0: float = N0
    lambda_min: float = 0.1
    lambda_max: float = 1000.0
    d_max: float = 1e4
    variant: str = "corrected"

    NAME: ClassVar[str] = "aitsm"
    VARIANTS: ClassVar[tuple[str, ...]] = ("corrected", "paper")
    NUMERIC: ClassVar[tuple[str, ...]] = (
        "k1", "k2", "lambda0", "eta0", "eta1", "eta2", "mu1", "mu2", "mu3", "xi1", "xi2",
        "eps1", "eps2", "m0", "n0", "lambda_min", "lambda_max", "d_max", "variant",
    )

    def __post_init__(self) -> None:
        check_finite(self, self.NUMERIC[:-1])
        if self.variant not in self.VARIANTS:
            raise ConfigError(
                f"AITSMGains.variant must be one of {self.VARIANTS}, got {self.variant!r}"
            )
        for n in ("mu1", "mu2", "mu3", "m0", "lambda_min"):
            if getattr(self, n) <= 0:
                raise ConfigError(f"AITSMGains.{n} must be > 0, got {getattr(self, n)!r}")
        for n in ("k1", "k2", "eta0", "eta1", "eta2", "xi1", "xi2", "eps1", "eps2", "d_max"):
            if getattr(self, n) < 0:
                raise ConfigError(f"AITSMGains.{n} must be >= 0, got {getattr(self, n)!r}")
        if not self.lambda_min <= self.lambda0 <= self.lambda_max:
            raise ConfigError(
                f"AITSMGains.lambda0 = {self.lambda0!r} must lie in [lambda_min, lambda_max] = "
                f"[{self.lambda_min!r}, {self.lambda_max!r}]"
            )

    def to_dict(self) -> dict[str, Any]:
        """Field name → value, as gain files and sweep tables use."""
        return asdict(self)

    def as_row(self) -> tuple[float, ...]:
        """The kernels' numeric row (variant as its index in VARIANTS)."""
        vals = [float(getattr(self, n)) for n in self.NUMERIC[:-1]]
        return (*vals, float(self.VARIANTS.index(self.variant)))
