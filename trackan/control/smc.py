"""SMC baseline (paper eqs 38–39, CONTROLLERS.md §4)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

from trackan.control._gains import check_finite
from trackan.errors import ConfigError

__all__ = ["SMCGains"]


@dataclass(frozen=True, slots=True)
class SMCGains:
    """SMC gains; defaults are the paper's Table 1.

    ``s = ω − ω_d``; ``u = FF − k·s − eta·sw(s)`` with ``sw = sgn`` (``boundary = 0``, the paper)
    or ``sat(s/boundary)``. Feed-forward ``FF = ω_d`` as printed (``variant="paper"``) or
    ``n0·ω_d + m0·dω_d/dt`` with the nominal plant (``variant="model"``).

    Attributes:
        k: proportional sliding gain K [V·s/rad].
        eta: switching gain η [V].
        variant: ``"paper"`` or ``"model"``.
        boundary: boundary-layer width φ [rad/s]; 0 is the discontinuous sgn.
    """

    k: float = 3.2
    eta: float = 0.51
    variant: str = "paper"
    boundary: float = 0.0

    NAME: ClassVar[str] = "smc"
    VARIANTS: ClassVar[tuple[str, ...]] = ("paper", "model")
    NUMERIC: ClassVar[tuple[str, ...]] = ("k", "eta", "variant", "boundary")

    def __post_init__(self) -> None:
        check_finite(self, ("k", "eta", "boundary"))
        if self.variant not in self.VARIANTS:
            raise ConfigError(
                f"SMCGains.variant must be one of {self.VARIANTS}, got {self.variant!r}"
            )
        if self.boundary < 0:
            raise ConfigError(f"SMCGains.boundary must be >= 0, got {self.boundary!r}")

    def to_dict(self) -> dict[str, Any]:
        """Field name → value, as gain files and sweep tables use."""
        return asdict(self)

    def as_row(self) -> tuple[float, ...]:
        """The kernels' numeric row (variant as its index in VARIANTS)."""
        return (self.k, self.eta, float(self.VARIANTS.index(self.variant)), self.boundary)
