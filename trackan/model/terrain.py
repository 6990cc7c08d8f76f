"""Track–terrain interaction: Bekker pressure–sinkage, Janosi–Hanamoto shear (paper §2, eqs 1–7).

Pure functions in SI units: lengths [m], forces [N], pressures [Pa], angles [rad] unless a name
says ``_deg``. One track has contact length L, width b, area A = b·L and carries normal load W.

* `bekker_pressure` (eq 1): ``p = (kc/b + kφ)·z^n``.
* `janosi_shear` (eq 2): ``τ = (c + p·tanφ)·(1 − exp(−j/K))``.
* Closed forms for a uniformly loaded track: `sinkage` ``z0 = (W/(bL(kc/b + kφ)))^(1/n)``,
  `compaction_resistance` ``Rc = b(kc/b + kφ)·z0^(n+1)/(n+1)``, and `tractive_effort`
  ``F(i) = (A·c + W·tanφ)·[1 − K/(iL)·(1 − exp(−iL/K))]`` (shear displacement j = i·x growing
  linearly from the front of the track). `tractive_effort_numeric` integrates eq 5 along the
  track instead, as an independent check.
* `turn_shear_forces`: the longitudinal and lateral shear forces of both tracks of a vehicle
  turning about its centre (eqs 3–7), by integration along each track. The paper prints eq 7 as
  ``cos δ = x^(1/2)/√(x² + (B/2)²)``; the geometry (a point at x along a track at B/2 from the
  centre line, sliding perpendicular to its radius) gives ``cos δ = x/√(x² + (B/2)²)``, which is
  what is used.
* `turning_resistance`: the simple skid-steer moment ``M_r = μ_t·W·L/4`` with Wong's
  ``μ_t = μ_max/(0.925 + 0.15·R/B)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from trackan.errors import ModelError

__all__ = [
    "SOIL_PRESETS",
    "SoilParams",
    "bekker_pressure",
    "compaction_resistance",
    "janosi_shear",
    "max_thrust",
    "sinkage",
    "soil",
    "tractive_effort",
    "tractive_effort_numeric",
    "turn_shear_forces",
    "turning_resistance",
]


@dataclass(frozen=True, slots=True)
class SoilParams:
    """Bekker–Janosi soil parameters, SI.

    Attributes:
        name: label.
        n: sinkage exponent [–].
        kc: cohesive modulus [N/m^(n+1)].
        kphi: frictional modulus [N/m^(n+2)].
        c: cohesion [Pa].
        phi: internal friction angle [rad].
        K: shear deformation modulus [m].
    """

    name: str
    n: float
    kc: float
    kphi: float
    c: float
    phi: float
    K: float

    def __post_init__(self) -> None:
        for f in ("n", "kc", "kphi", "c", "phi", "K"):
            v = getattr(self, f)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ModelError(f"SoilParams.{f} must be a finite number, got {v!r}")
        if self.n <= 0 or self.K <= 0:
            raise ModelError(f"SoilParams: n and K must be > 0, got n={self.n}, K={self.K}")
        if self.kc < 0 or self.kphi < 0 or self.c < 0:
            raise ModelError("SoilParams: kc, kphi and c must be >= 0")
        if not 0 <= self.phi < math.pi / 2:
            raise ModelError(f"SoilParams.phi must lie in [0, π/2), got {self.phi}")

    @classmethod
    def from_wong(cls, name: str, n: float, kc_kN: float, kphi_kN: float, c_kPa: float,
                  phi_deg: float, K: float) -> SoilParams:
        """From the units of Wong's table: kc [kN/m^(n+1)], kφ [kN/m^(n+2)], c [kPa], φ [°]."""
        return cls(name, n, kc_kN * 1e3, kphi_kN * 1e3, c_kPa * 1e3, math.radians(phi_deg), K)

    def k_eq(self, b: float) -> float:
        """Equivalent stiffness ``kc/b + kφ`` [N/m^(n+2)] for a plate or track of width b."""
        return self.kc / b + self.kphi

    def with_(self, **changes: float) -> SoilParams:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


#: Presets from Wong, *Theory of Ground Vehicles*, table of terrain values (n, kc, kφ, c, φ as
#: printed there, converted to SI). Dry sand, sandy loam (LLL, 15 % moisture), clayey soil
#: (38 %) and LETE sand were cross-checked against independent public copies of the table; heavy
#: clay (WES, 25 %) and snow (U.S.) are as transcribed. The table gives no shear modulus K: the
#: K values here are typical ones and are assumptions (dry sand 25 mm as in the loose-sand
#: literature, LETE sand 12 mm, clays 6 mm, sandy loam 25 mm, snow 40 mm).
SOIL_PRESETS: dict[str, SoilParams] = {
    "dry-sand": SoilParams.from_wong("dry-sand", 1.1, 0.99, 1528.43, 1.04, 28.0, 0.025),
    "sandy-loam": SoilParams.from_wong("sandy-loam", 0.7, 5.27, 1515.04, 1.72, 29.0, 0.025),
    "clayey-soil": SoilParams.from_wong("clayey-soil", 0.5, 13.19, 692.15, 4.14, 13.0, 0.006),
    "heavy-clay": SoilParams.from_wong("heavy-clay", 0.13, 12.70, 1555.95, 68.95, 34.0, 0.006),
    "snow": SoilParams.from_wong("snow", 1.6, 4.37, 196.72, 1.03, 19.7, 0.040),
    "lete-sand": SoilParams.from_wong("lete-sand", 0.79, 102.0, 5301.0, 1.3, 31.1, 0.012),
}


def soil(name_or_params: str | SoilParams) -> SoilParams:
    """A preset by name (see `SOIL_PRESETS`), or the given SoilParams."""
    if isinstance(name_or_params, SoilParams):
        return name_or_params
    try:
        return SOIL_PRESETS[name_or_params]
    except KeyError:
        raise ModelError(f"unknown soil {name_or_params!r}; presets: "
                         f"{', '.join(SOIL_PRESETS)}") from None


def bekker_pressure(z: float | np.ndarray, b: float, s: SoilParams) -> float | np.ndarray:
    """Normal pressure [Pa] at sinkage z [m] under a plate of width b [m] (eq 1)."""
    out = s.k_eq(b) * np.power(np.maximum(z, 0.0), s.n)
    return float(out) if np.ndim(out) == 0 else np.asarray(out)


def janosi_shear(j: float | np.ndarray, p: float | np.ndarray, s: SoilParams
                 ) -> float | np.ndarray:
    """Shear stress [Pa] at shear displacement j [m] under normal pressure p [Pa] (eq 2).

    Odd in j: the stress opposes the sliding direction.
    """
    j = np.asarray(j, dtype=np.float64)
    out = (s.c + np.asarray(p) * math.tan(s.phi)) * np.sign(j) * (-np.expm1(-np.abs(j) / s.K))
    return float(out) if out.ndim == 0 else np.asarray(out)


def sinkage(W: float, b: float, L: float, s: SoilParams) -> float:
    """Static sinkage z0 [m] of a track under load W [N] (uniform pressure W/(bL))."""
    return float((W / (b * L * s.k_eq(b))) ** (1.0 / s.n))


def compaction_resistance(W: float, b: float, L: float, s: SoilParams) -> float:
    """Compaction (motion) resistance Rc [N] of one track: ``b·k_eq·z0^(n+1)/(n+1)``."""
    z0 = sinkage(W, b, L, s)
    return float(b * s.k_eq(b) * z0 ** (s.n + 1.0) / (s.n + 1.0))


def max_thrust(W: float, b: float, L: float, s: SoilParams) -> float:
    """The thrust limit ``A·c + W·tanφ`` [N] (Mohr–Coulomb on the contact area)."""
    return float(b * L * s.c + W * math.tan(s.phi))


def _shape(x: np.ndarray) -> np.ndarray:
    """``1 − (1 − e^−x)/x`` for x >= 0, stable at 0 (series x/2 − x²/6 + x³/24)."""
    x = np.asarray(x, dtype=np.float64)
    small = x < 1e-4
    xs = np.where(small, 1.0, x)
    big = 1.0 + np.expm1(-xs) / xs
    return np.where(small, x / 2 - x * x / 6 + x**3 / 24, big)


def tractive_effort(slip: float | np.ndarray, W: float, b: float, L: float, s: SoilParams
                    ) -> float | np.ndarray:
    """Tractive effort F [N] of one track at slip i (closed form; odd in i for skid)."""
    i = np.asarray(slip, dtype=np.float64)
    f = max_thrust(W, b, L, s) * np.sign(i) * _shape(np.abs(i) * L / s.K)
    return float(f) if f.ndim == 0 else f


def tractive_effort_numeric(slip: float, W: float, b: float, L: float, s: SoilParams,
                            n_points: int = 4001) -> float:
    """Tractive effort by integrating eq 5 along the track (trapezoid), pressure W/(bL),
    shear displacement j(x') = i·x' at distance x' from the front; an independent check."""
    xp = np.linspace(0.0, L, n_points)
    p = W / (b * L)
    tau = janosi_shear(slip * xp, p, s)
    return float(b * np.trapezoid(tau, xp))


def turn_shear_forces(slip_left: float, slip_right: float, W_left: float, W_right: float,
                      b: float, L: float, B: float, s: SoilParams, n_points: int = 801
                      ) -> dict[str, float]:
    """Shear forces of both tracks while turning about the vehicle centre (eqs 3–7, as printed
    but for eq 7's exponent).

    Each track's contact patch runs from x = L/2 (front) to −L/2 at ±B/2 from the centre
    line; the shear displacement grows from the front, ``j = i·(L/2 − x)``; eq 5 weights the
    stress by ``cos δ = x/√(x² + (B/2)²)`` and eq 6 by ``sin δ = (B/2)/√(x² + (B/2)²)``, δ being
    the angle of the sliding velocity at abscissa x. With j growing towards the rear, where
    cos δ < 0, eq 5's longitudinal integral is small and can be negative: it describes the spin
    component, not propulsion — the vehicle model uses `tractive_effort` and
    `turning_resistance` for that. Returns the longitudinal forces
    ``Fy_left, Fy_right`` [N] (eq 5), lateral ``Fx_left, Fx_right`` [N] (eq 6), and the moment
    about the centre of the longitudinal forces ``Mz`` [N·m] (positive counter-clockwise).
    """
    x = np.linspace(-L / 2, L / 2, n_points)
    rad = np.hypot(x, B / 2)
    cos_d = x / rad  # eq 7, with x (not x^1/2)
    sin_d = (B / 2) / rad
    out: dict[str, float] = {}
    for side, i, W in (("left", slip_left, W_left), ("right", slip_right, W_right)):
        tau = janosi_shear(i * (L / 2 - x), W / (b * L), s)
        out[f"Fy_{side}"] = float(b * np.trapezoid(tau * cos_d, x))
        out[f"Fx_{side}"] = float(b * np.trapezoid(tau * sin_d, x) * (-1 if side == "left" else 1))
    out["Mz"] = (out["Fy_right"] - out["Fy_left"]) * B / 2
    return out


def turning_resistance(W: float, L: float, R: float, B: float, mu_max: float = 0.5) -> float:
    """Skid-steer turning resistance moment M_r [N·m] at turn radius R [m] (Wong).

    ``M_r = μ_t·W·L/4`` with ``μ_t = μ_max/(0.925 + 0.15·R/B)``; W the vehicle weight [N].
    """
    mu_t = mu_max / (0.925 + 0.15 * abs(R) / B)
    return float(mu_t * W * L / 4.0)
