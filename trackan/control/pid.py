"""PID baseline (paper eq 37, CONTROLLERS.md §5)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

from trackan.control._gains import check_finite
from trackan.errors import ConfigError

__all__ = ["PIDGains"]


@dataclass(frozen=True, slots=True)
class PIDGains:
    """PID gains; defaults are the paper's Table 1.

    ``e_p = ω_d − ω``; ``u[k] = kp·e_p[k] + ki·dt·Σ_{j<k} e_p[j] + kd·D[k]`` with
    ``D[k] = (e_p[k] − e_p[k−1])/dt`` (backward difference, ``e_p[−1] = e_p[0]``), optionally
    low-pass filtered with time constant ``d_filter_tau`` [s] (0 = off, the paper's PID).

    Attributes:
        kp: proportional gain [V·s/rad].
        ki: integral gain [V/rad].
        kd: derivative gain [V·s²/rad].
        anti_windup: clamp the integrator while ``u`` is saturated in the direction of ``e_p``
            (False reproduces a plain PID).
        d_filter_tau: derivative low-pass time constant [s] (trackan extension, default off).
    """

    kp: float = 8.2
    ki: float = 1.3
    kd: float = 0.1
    anti_windup: bool = True
    d_filter_tau: float = 0.0

    NAME: ClassVar[str] = "pid"
    VARIANTS: ClassVar[tuple[str, ...]] = ()
    NUMERIC: ClassVar[tuple[str, ...]] = ("kp", "ki", "kd", "anti_windup", "d_filter_tau")

    def __post_init__(self) -> None:
        check_finite(self, ("kp", "ki", "kd", "d_filter_tau"))
        if self.d_filter_tau < 0:
            raise ConfigError(f"PIDGains.d_filter_tau must be >= 0, got {self.d_filter_tau!r}")

    def to_dict(self) -> dict[str, Any]:
        """Field name → value, as gain files and sweep tables use."""
        return asdict(self)

    def as_row(self) -> tuple[float, ...]:
        """The kernels' numeric row."""
        return (self.kp, self.ki, self.kd, float(self.anti_windup), self.d_filter_tau)
