"""Identifying Bekker–Janosi soil parameters, from test-rig tables or from a driving log.

Rig data (`identify_soil`):

* plate sinkage: pressure p [Pa] vs sinkage z [m] for one or more plate widths b [m], model
  ``p = (kc/b + kφ)·z^n`` (`trackan.model.terrain.bekker_pressure`), fitted in log space (the
  errors of such tables are multiplicative). With two or more widths n, kc and kφ are fitted;
  with one width only ``k_eq = kc/b + kφ`` and n are determined, and the fit says so instead of
  splitting k_eq.
* shear box: shear stress τ [Pa] vs displacement j [m] at normal pressures σ [Pa], model
  ``τ = (c + σ·tanφ)·(1 − exp(−j/K))``. With two or more normal pressures c, φ and K; with one,
  ``τ_max = c + σ·tanφ`` and K.

Driving log (`identify_soil_from_run`): per side the slip ``i = 1 − v_side/(ω·r_s)`` (with
``v_side = v ∓ r·B/2``) and the thrust ``F = d/G`` from the load the drive model leaves
(`trackan.model.drive.reconstruct_load` with the drive's own m, n — not a driving-log m_eff, which
has absorbed the body's inertia — and G the drive's volts per newton of track force); fitted to
Janosi's ``F(i) = F_max·[1 − K/(iL)·(1 − exp(−iL/K))]``. One log has one vehicle weight W:
``F_max = A·c + W·tanφ`` is determined, c and φ separately are not; compaction resistance needs
a hard-ground baseline and is never claimed.

Every fit returns values, 95 % intervals (Jacobian, ±1.96·se), the correlation matrix, and the
lists of parameters the data determine and do not (an interval wider than ±`REL_CI_MAX` of the
value, or a parameter the design cannot separate).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import block_diag
from scipy.optimize import least_squares

from trackan.errors import SoilFitError
from trackan.identify._intervals import Z95, intervals, jacobian_covariance
from trackan.model.drive import DriveParams, reconstruct_load
from trackan.run import SIDES, FieldRun

__all__ = ["SoilFit", "identify_soil", "identify_soil_from_run"]

REL_CI_MAX = 0.25


@dataclass(frozen=True)
class SoilFit:
    """Soil parameters with intervals; ``determined`` / ``undetermined`` say which are known."""

    values: dict[str, float]
    ci: dict[str, tuple[float, float]]
    names: tuple[str, ...]
    corr: np.ndarray
    determined: tuple[str, ...]
    undetermined: tuple[str, ...]
    notes: tuple[str, ...] = ()
    units: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"values": {k: (v if k in self.determined else None)
                           for k, v in self.values.items()},
                "estimate": dict(self.values), "ci": {k: list(v) for k, v in self.ci.items()},
                "corr": {"names": list(self.names), "matrix": self.corr.tolist()},
                "determined": list(self.determined), "undetermined": list(self.undetermined),
                "units": dict(self.units), "notes": list(self.notes)}

    def describe(self) -> list[str]:
        lines = ["soil:"]
        for k, v in self.values.items():
            unit = self.units.get(k, "")
            if k in self.determined:
                lo, hi = self.ci.get(k, (math.nan, math.nan))
                lines.append(f"  {k} = {v:.4g} {unit} [{lo:.4g}, {hi:.4g}]")
            else:
                lines.append(f"  {k}: not determined by these data")
        lines += [f"  note: {n}" for n in self.notes]
        return lines



def _nls(fun: Any, x0: np.ndarray, names: Sequence[str], lower: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares with Jacobian intervals: (values, se, corr)."""

    lo = lower if lower is not None else np.full(x0.size, -np.inf)
    sol = least_squares(fun, x0, bounds=(lo, np.full(x0.size, np.inf)), x_scale="jac")
    _, se, corr = jacobian_covariance(sol.jac, sol.fun)
    return sol.x, se, corr


def _judge(names: Sequence[str], x: np.ndarray, se: np.ndarray) -> tuple[list[str], list[str]]:
    det: list[str] = []
    und: list[str] = []
    for nm, v, e in zip(names, x, se, strict=True):
        # a zero se is a singular Jacobian (a parameter on a flat or bounded direction)
        (det if np.isfinite(e) and 0 < Z95 * e <= REL_CI_MAX * abs(v) else und).append(nm)
    return det, und


def _arr(x: Any, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    if not np.isfinite(a).all():
        raise SoilFitError(f"{what} holds non-finite values")
    return a


def _stack(tables: Sequence[tuple[float, Any, Any]], what: str, xname: str, yname: str, *,
           positive_x: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """Rig tables ``(level, x, y)`` → (level per point, x, y, the y of each table); checked:
    equal lengths, level > 0, x > 0 (or >= 0), plate pressures > 0."""
    levels, xs, ys = [], [], []
    for level, x, y in tables:
        x_a, y_a = _arr(x, f"{what} {level!r}: {xname}"), _arr(y, f"{what} {level!r}: {yname}")
        bad_x = (x_a <= 0).any() if positive_x else (x_a < 0).any()
        if x_a.size != y_a.size or bad_x or level <= 0 or (positive_x and (y_a <= 0).any()):
            raise SoilFitError(f"{what} {level!r}: {xname} and {yname} must be of equal length, "
                               f"the level > 0 and {xname} {'>' if positive_x else '>='} 0"
                               + (f", {yname} > 0" if positive_x else ""))
        levels.append(np.full(x_a.size, float(level)))
        xs.append(x_a)
        ys.append(y_a)
    return np.concatenate(levels), np.concatenate(xs), np.concatenate(ys), ys


#: what a table fit returns: values, se, determined, undetermined, names, corr, notes
_Fit = tuple[dict[str, float], np.ndarray, list[str], list[str], list[str], np.ndarray, list[str]]


def _plate(tables: Sequence[tuple[float, Any, Any]]) -> _Fit:
    b_all, z_all, p_all, _ = _stack(tables, "plate table of width", "sinkage", "pressure",
                                    positive_x=True)
    widths = np.unique(b_all)
    notes: list[str] = []
    if z_all.size < 4:
        raise SoilFitError(f"{z_all.size} plate points; at least 4 are needed")
    lz, lp = np.log(z_all), np.log(p_all)
    if widths.size == 1:
        # log p = log k_eq + n log z: linear
        n0, lk = np.polyfit(lz, lp, 1)
        names = ["n", "k_eq"]

        def f1(x: np.ndarray) -> np.ndarray:
            return np.asarray(np.log(x[1]) + x[0] * lz - lp)

        x, se, corr = _nls(f1, np.array([n0, math.exp(lk)]), names, np.array([1e-6, 1e-9]))
        det, und = _judge(names, x, se)
        und += ["kc", "kphi"]
        notes.append(f"one plate width ({widths[0]:g} m): only k_eq = kc/b + kφ at that width "
                     "and n are determined; kc and kφ need two or more widths")
        return dict(zip(names, x.tolist(), strict=True)), se, det, und, names, corr, notes
    # per-width k_eq first (shared n), then kc, kφ by regression of k_eq on 1/b: start values
    n0, _ = np.polyfit(lz, lp, 1)
    keq = np.array([math.exp(np.mean(lp[b_all == w] - n0 * lz[b_all == w])) for w in widths])
    kc0, kphi0 = np.polyfit(1 / widths, keq, 1)
    names = ["n", "kc", "kphi"]

    def f3(x: np.ndarray) -> np.ndarray:
        k = x[1] / b_all + x[2]
        return np.asarray(np.log(np.maximum(k, 1e-300)) + x[0] * lz - lp)

    x, se, corr = _nls(f3, np.array([n0, kc0, max(kphi0, 1.0)]), names)
    det, und = _judge(names, x, se)
    return dict(zip(names, x.tolist(), strict=True)), se, det, und, names, corr, notes


def _shear(tables: Sequence[tuple[float, Any, Any]]) -> _Fit:
    s_all, j_all, t_all, ts = _stack(tables, "shear table at σ =", "displacement", "stress",
                                     positive_x=False)
    sig = np.unique(s_all)
    notes: list[str] = []
    tmax0 = float(t_all.max())
    k0 = float(np.median(j_all)) / 3 or 0.01
    # each table weighted by its own stress level: the errors of such tables are relative
    scale = np.concatenate([np.full(t.size, max(float(np.abs(t).max()), 1e-9)) for t in ts])
    if sig.size == 1:
        names = ["tau_max", "K"]

        def f2(x: np.ndarray) -> np.ndarray:
            return np.asarray((x[0] * -np.expm1(-j_all / x[1]) - t_all) / scale)

        x, se, corr = _nls(f2, np.array([tmax0, k0]), names, np.array([0.0, 1e-6]))
        det, und = _judge(names, x, se)
        und += ["c", "phi"]
        notes.append(f"one normal pressure ({sig[0]:g} Pa): only τ_max = c + σ·tanφ and K are "
                     "determined; c and φ need two or more")
        return dict(zip(names, x.tolist(), strict=True)), se, det, und, names, corr, notes
    # start: τ_max per σ from the largest displacements, then c, tanφ by a line
    tm = np.array([t_all[s_all == s].max() for s in sig])
    tanp, c0 = np.polyfit(sig, tm, 1)
    names = ["c", "phi", "K"]

    def f3(x: np.ndarray) -> np.ndarray:
        return np.asarray(((x[0] + s_all * math.tan(x[1])) * -np.expm1(-j_all / x[2]) - t_all)
                          / scale)

    x, se, corr = _nls(f3, np.array([max(c0, 1.0), math.atan(max(tanp, 0.01)), k0]), names,
                       np.array([-np.inf, 0.0, 1e-6]))
    det, und = _judge(names, x, se)
    return dict(zip(names, x.tolist(), strict=True)), se, det, und, names, corr, notes


_UNITS = {"n": "", "kc": "N/m^(n+1)", "kphi": "N/m^(n+2)", "k_eq": "N/m^(n+2)", "c": "Pa",
          "phi": "rad", "K": "m", "tau_max": "Pa", "F_max": "N"}


def identify_soil(plate: Sequence[tuple[float, Any, Any]] | None = None,
                  shear: Sequence[tuple[float, Any, Any]] | None = None) -> SoilFit:
    """Fit rig tables (module docstring).

    Args:
        plate: ``(b [m], z [m], p [Pa])`` per plate width.
        shear: ``(σ [Pa], j [m], τ [Pa])`` per normal pressure.
    """
    if not plate and not shear:
        raise SoilFitError("give plate-sinkage and/or shear-box tables")
    values: dict[str, float] = {}
    ci: dict[str, tuple[float, float]] = {}
    names: list[str] = []
    blocks: list[np.ndarray] = []
    det: list[str] = []
    und: list[str] = []
    notes: list[str] = []
    fits = ([_plate(plate)] if plate else []) + ([_shear(shear)] if shear else [])
    for v, se, d, u, nm, corr, nt in fits:
        values.update(v)
        ci.update(intervals(nm, np.array([v[k] for k in nm]), se))
        names += nm
        blocks.append(corr)
        det += d
        und += u
        notes += nt

    return SoilFit(values, ci, tuple(names), block_diag(*blocks), tuple(det),
                   tuple(dict.fromkeys(und)), tuple(notes),
                   {k: _UNITS.get(k, "") for k in values})


def identify_soil_from_run(run: FieldRun, drive_fit: Any = None, *,
                           drive: DriveParams | dict[str, DriveParams] | None = None,
                           drive_gain: float = 0.008, min_slip: float = 0.01,
                           min_speed: float = 0.1) -> SoilFit:
    """K and F_max from a driving log (module docstring).

    ``drive``: the drive's own (m, n) per side (default: the nominal TR400 plant — a driving
    log's identified m is an effective one, see `trackan.identify.drive`); ``drive_gain``: G
    [V/N], volts of drive load per newton of track force (TR400-like default, as in
    `trackan.model.vehicle.VehicleParams.load_gain`). ``drive_fit`` is accepted for the CLI and
    used only for its n when ``drive`` is not given.
    """

    geo = run.meta.vehicle
    need = ["v", "yaw_rate"] + [f"{s}.{g}" for s in SIDES for g in ("omega", "u")]
    miss = [c for c in need if c not in run.data.columns]
    if miss:
        raise SoilFitError(f"{run.meta.source}: soil from a driving log needs {', '.join(miss)}")
    v = run.data["v"].to_numpy(np.float64)
    r = run.data["yaw_rate"].to_numpy(np.float64)
    notes = [f"thrust F = d/G with G = {drive_gain:g} V/N"]
    slips, forces = [], []
    for s, sgn in (("left", -1.0), ("right", 1.0)):
        if isinstance(drive, dict):
            dp = drive[s]
        elif isinstance(drive, DriveParams):
            dp = drive
        else:
            dp = DriveParams.nominal()
            n_id = getattr(drive_fit[s], "n", None) if drive_fit is not None else None
            if n_id is not None:
                dp = DriveParams(dp.m, float(n_id))
        w = run.data[f"{s}.omega"].to_numpy(np.float64)
        u = run.data[f"{s}.u"].to_numpy(np.float64)
        d = reconstruct_load(w, u, run.dt, dp)
        vt = w * geo.sprocket_radius
        vs = v + sgn * r * geo.track_gauge / 2
        with np.errstate(invalid="ignore", divide="ignore"):
            i = 1.0 - vs / vt
        keep = (vt > min_speed) & (i > min_slip) & (i < 0.95) & np.isfinite(i) & np.isfinite(d)
        slips.append(i[keep])
        forces.append(d[keep] / drive_gain)
        notes.append(f"{s}: {int(keep.sum())} samples with slip in ({min_slip:g}, 0.95) and "
                     f"track speed > {min_speed:g} m/s; drive m = {dp.m:g}, n = {dp.n:g}")
    i_all, f_all = np.concatenate(slips), np.concatenate(forces)
    if i_all.size < 20:
        raise SoilFitError(f"{run.meta.source}: {i_all.size} usable slip samples; the log does not "
                           "show the tracks slipping enough to fit K and F_max")
    L = geo.track_length

    def model(x: np.ndarray, i: np.ndarray) -> np.ndarray:
        q = i * L / x[1]
        return np.asarray(x[0] * (1 - -np.expm1(-q) / q))

    scale = max(float(np.abs(f_all).max()), 1e-9)
    x0 = np.array([float(np.percentile(f_all, 95)) * 1.2 + 1.0, 0.02])
    names = ["F_max", "K"]
    x, se, corr = _nls(lambda x: (model(x, i_all) - f_all) / scale, x0, names,
                       np.array([0.0, 1e-5]))
    det, und = _judge(names, x, se)
    if abs(corr[0, 1]) > 0.99 or x[1] > 2 * L:
        notes.append(f"the slips seen keep i·L/K small (K = {x[1]:.3g} m against L = {L:g} m, "
                     f"correlation {corr[0, 1]:+.3f}): only the initial slope F_max·L/(2K) "
                     f"= {x[0] * L / (2 * x[1]):.4g} N per unit slip is determined")
        det, und = [], ["F_max", "K"]
    if float(i_all.max()) < 3 * x[1] / L:
        notes.append(f"slip stays below {i_all.max():.3g}: the thrust never nears F_max, so "
                     "F_max is an extrapolation")
    und += ["c", "phi", "compaction"]
    notes.append("one vehicle weight: F_max = A·c + W·tanφ is determined as a whole, not c and "
                 "φ; compaction resistance needs a hard-ground baseline")
    vals = dict(zip(names, x.tolist(), strict=True))
    ci = intervals(names, x, se)
    return SoilFit(vals, ci, tuple(names), corr, tuple(det), tuple(dict.fromkeys(und)),
                   tuple(notes), {k: _UNITS[k] for k in vals})
