"""The coupled plant a replay runs: two drives, their tracks' thrust on slip, and the body.

Per side i (``L``, ``R``), in volts like the drive model of docs/controllers.md §1::

    m_i·dω_i/dt + n_i·ω_i + T_i + d_i(t) = u_i                 drive (d_i: residual load)
    T_i = T_max·sgn(s_i)·S(|s_i|·κ),   s_i = (r_s·ω_i − v_i) / max(|r_s·ω_i|, |v_i|, v_ε)
    v_L, v_R = v ∓ r·B/2                                        track ground speeds
    M·dv/dt = T_L + T_R − R(t)                                  body, forward
    I·dr/dt = (T_R − T_L)·B/2 − Mz(t)                           body, yaw

T is the track thrust reflected into the drive (volts: G·F for G volts per newton), with
Janosi's shape ``S(x) = 1 − (1 − e^−x)/x`` (x = s·L/K) approximated by the rational
``x(x + 3)/(x² + 4x + 6)`` (same slope 1/2 at 0, same limit 1, within 2.5 % everywhere; no
exp, so the kernels' loops vectorise). M and I are the body's mass and yaw inertia in the same
units (G·M [V·s²/m], G·I_z [V·s²·m]); R(t), Mz(t) and d_i(t) are what the model does not
explain (rolling and turning resistance, soil that changes, anything else), kept as residual
time series on the replay clock. The slip is regularised by v_ε at standstill.

**Discretisation.** The command is held over the control period dt (zero-order hold), shifted
by a dead time ``lag`` < dt (the motor's electrical lag: the first ``lag`` seconds of a period
still see the previous command). The period is integrated in ``substeps`` steps h = dt/n, each
exact for the drive's own (m, n) (ZOH coefficients of h) and linearly implicit in the thrust
(T at the end of the step ≈ T + ∂T/∂ω·Δω + ∂T/∂v·Δv, solved with the body's two equations as
one 4×4 linear system, which reduces to a symmetric positive-definite 2×2). The thrust's slip
stiffness makes this coupling stiff (a slip time constant of a few ms against dt = 10 ms):
explicit steps would be unstable, the implicit ones are not.

**Residuals** (`invert`): d_L, d_R, R, Mz of each period such that one period of the model from
the logged state reproduces the next logged state exactly (Newton on the 4×4, nearly affine
map). The replay integrates the same discrete model, so replaying the logged controller on the
logged states reproduces them.

All step functions are compiled (numba) and shared by the identification, the inversion and the
replay kernels; their ``py_func`` is the plain-Python oracle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from trackan._numba import njit, side_by_side
from trackan.errors import ModelError
from trackan.model.drive import DriveParams, zoh

__all__ = [
    "DEFECT_TOL",
    "N_PLANT",
    "SENSORS",
    "CoupledPlant",
    "coupled_period",
    "invert",
    "invert_exact",
    "invert_many",
    "invert_mean",
    "simulate",
    "substep",
    "thrust",
]

#: parameters of a compiled plant row (`CoupledPlant.row`)
#: Newton iterations per period of `invert` (a few to converge, the rest polish the last bits)
MAX_NEWTON = 40
#: the largest inversion defect [state units: rad/s, m/s] accepted. Newton meets the logged
#: state to rounding almost everywhere; at a kink of the slip's regularisation it can stall a
#: few 1e-5 short, and that miss is then kept with the rounding (`invert_exact`'s E), so the
#: replay still meets the logged state — a tenth of a good encoder's noise. More than this is a
#: period the model cannot reproduce (wrong units, a non-finite state): refused.
DEFECT_TOL = 1e-3

(P_AL, P_BL, P_AR, P_BR, P_TMAX, P_KAPPA, P_M, P_I, P_HALF, P_RS, P_VEPS, P_H, P_LAG,
 P_NSUB, P_SENSE) = range(15)
N_PLANT = 15
#: what the log's ω is: ``"sample"`` (the speed at the sample) or ``"mean"`` (the mean over
#: the period just ended, as encoder counts differenced per period give)
SENSORS = ("sample", "mean")


@dataclass(frozen=True, slots=True)
class CoupledPlant:
    """Parameters of the coupled plant (module docstring).

    Attributes:
        left, right: the drives (m, n) [V·s²/rad, V·s/rad].
        thrust_max: T_max [V], the thrust limit reflected into the drive.
        slip_scale: κ = L/K [–], the Janosi shape's argument per unit slip.
        body_mass: M [V·s²/m]. body_inertia: I [V·s²·m].
        sprocket_radius: r_s [m]. track_gauge: B [m].
        lag: dead time of the command [s], 0 <= lag < dt.
        slip_eps: slip regularisation speed v_ε [m/s].
        substeps: integration steps per control period.
        sensor: what the controller sees of ω (`SENSORS`): ``"sample"``, the speed at the
            sample, or ``"mean"``, the mean over the period just ended, which encoder counts
            differenced per period give (the replay kernels take the trapezoid of the last two
            samples; `trackan.engine` inverts the log's means onto the sample times).
    """

    left: DriveParams
    right: DriveParams
    thrust_max: float
    slip_scale: float
    body_mass: float
    body_inertia: float
    sprocket_radius: float = 0.12
    track_gauge: float = 0.55
    lag: float = 0.0
    slip_eps: float = 0.2
    substeps: int = 2
    notes: tuple[str, ...] = field(default=(), compare=False)
    sensor: str = "sample"

    def __post_init__(self) -> None:
        for name in ("thrust_max", "slip_scale", "body_mass", "body_inertia", "sprocket_radius",
                     "track_gauge", "slip_eps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ModelError(f"CoupledPlant.{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.lag) and self.lag >= 0):
            raise ModelError(f"CoupledPlant.lag must be finite and >= 0, got {self.lag!r}")
        if self.sensor not in SENSORS:
            raise ModelError(f"CoupledPlant.sensor must be one of {', '.join(SENSORS)}, got "
                             f"{self.sensor!r}")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 64):
            raise ModelError(f"CoupledPlant.substeps must be an integer in 1..64, got "
                             f"{self.substeps!r}")

    def drive(self, side: str) -> DriveParams:
        """The drive of ``side``."""
        return self.left if side == "left" else self.right

    @property
    def slip_stiffness(self) -> float:
        """∂T/∂s at zero slip, T_max·κ/2 [V per unit slip]."""
        return self.thrust_max * self.slip_scale / 2.0

    def effective_inertia(self, side: str) -> float:
        """What a slow controller sees when the body follows the track: m + M·r_s/2."""
        return self.drive(side).m + self.body_mass * self.sprocket_radius / 2.0

    def with_(self, **changes: object) -> CoupledPlant:
        """A copy with some fields changed."""
        return replace(self, **changes)  # type: ignore[arg-type]

    def row(self, dt: float) -> np.ndarray:
        """The compiled plant's parameter row for control period ``dt``."""
        if not self.lag < dt:
            raise ModelError(f"the command lag {self.lag:g} s must be shorter than the period "
                             f"{dt:g} s")
        h = dt / self.substeps
        a_l, b_l = zoh(self.left.m, self.left.n, h)
        a_r, b_r = zoh(self.right.m, self.right.n, h)
        out = np.empty(N_PLANT)
        out[[P_AL, P_BL, P_AR, P_BR]] = a_l, b_l, a_r, b_r
        out[P_TMAX], out[P_KAPPA] = self.thrust_max, self.slip_scale
        out[P_M], out[P_I] = self.body_mass, self.body_inertia
        out[P_HALF], out[P_RS] = self.track_gauge / 2.0, self.sprocket_radius
        out[P_VEPS], out[P_H] = self.slip_eps, h
        out[P_LAG], out[P_NSUB] = self.lag / h, float(self.substeps)
        out[P_SENSE] = 1.0 if self.sensor == "mean" else 0.0
        return out


@njit(cache=True, inline="always", error_model="numpy")
def thrust(w: float, vs: float, tmax: float, kappa: float, rs: float,  # pragma: no cover
           veps: float) -> tuple[float, float, float]:
    """T [V] of one track at wheel speed w and track ground speed vs, with ∂T/∂ω and ∂T/∂vs.
    Branch-free (selects) so that a loop over lanes vectorises."""
    vt = rs * w
    avt = abs(vt)
    avs = abs(vs)
    wheel_max = (avt >= avs) & (avt >= veps)
    ground_max = (not wheel_max) & (avs >= veps)
    den = avt if wheel_max else (avs if ground_max else veps)
    d_dw = (rs if vt >= 0.0 else -rs) if wheel_max else 0.0
    d_dv = (1.0 if vs >= 0.0 else -1.0) if ground_max else 0.0
    num = vt - vs
    s = num / den
    q = num / (den * den)
    ds_dw = rs / den - q * d_dw
    ds_dv = -1.0 / den - q * d_dv
    x = abs(s) * kappa
    top = x * (x + 3.0)
    bot = x * x + 4.0 * x + 6.0
    shape = top / bot
    dshape = ((2.0 * x + 3.0) * bot - top * (2.0 * x + 4.0)) / (bot * bot)
    sg = (1.0 if s > 0.0 else 0.0) - (1.0 if s < 0.0 else 0.0)
    dt_ds = tmax * kappa * dshape
    return tmax * sg * shape, dt_ds * ds_dw, dt_ds * ds_dv


@njit(cache=True, inline="always", error_model="numpy")
def substep(wl: float, wr: float, v: float, r: float, ul: float,  # pragma: no cover
            ur: float, dl: float, dr: float, rb: float, mz: float, al: float, bl: float,
            ar: float, br: float, tmax: float, kap: float, mass: float, inertia: float,
            half: float, rs: float, veps: float, h: float) -> tuple[float, float, float, float]:
    """One linearly implicit substep of length h (module docstring): states, held commands and
    residuals, the substep's ZOH coefficients and the plant's parameters as scalars (the
    kernels call it in a loop over lanes, which vectorises)."""
    tl, fl, gl_ = thrust(wl, v - half * r, tmax, kap, rs, veps)
    tr, fr, gr_ = thrust(wr, v + half * r, tmax, kap, rs, veps)
    il = 1.0 / (1.0 + bl * fl)
    ir = 1.0 / (1.0 + br * fr)
    cl = (al * wl + bl * (ul - dl - tl + fl * wl)) * il
    cr = (ar * wr + br * (ur - dr - tr + fr * wr)) * ir
    kl = -bl * gl_ * il
    kr = -br * gr_ * ir
    pl = tl + fl * (cl - wl)
    pr = tr + fr * (cr - wr)
    ql = gl_ * il
    qr = gr_ * ir
    a11 = mass / h - ql - qr
    a12 = half * (ql - qr)
    a22 = inertia / h - half * half * (ql + qr)
    r1 = pl + pr - rb
    r2 = half * (pr - pl) - mz
    inv = 1.0 / (a11 * a22 - a12 * a12)
    dv = (r1 * a22 - a12 * r2) * inv
    dr_ = (a11 * r2 - a12 * r1) * inv
    return cl + kl * (dv - half * dr_), cr + kr * (dv + half * dr_), v + dv, r + dr_


@njit(cache=True, inline="always", error_model="numpy")
def coupled_period(wl: float, wr: float, v: float, r: float,  # pragma: no cover
                   ul: float, ur: float, upl: float, upr: float, dl: float, dr: float,
                   rb: float, mz: float, P: np.ndarray) -> tuple[float, float, float, float]:
    """One control period: commands ``ul, ur`` held (the previous ``upl, upr`` for the first
    ``lag`` of it), residuals held; ``P`` a `CoupledPlant.row`."""
    nsub = int(P[P_NSUB])
    lag = P[P_LAG]  # in substeps
    for k in range(nsub):
        f = min(max(lag - k, 0.0), 1.0)  # share of this substep still under the previous command
        wl, wr, v, r = substep(wl, wr, v, r, ul - f * (ul - upl), ur - f * (ur - upr), dl, dr,
                               rb, mz, P[P_AL], P[P_BL], P[P_AR], P[P_BR], P[P_TMAX],
                               P[P_KAPPA], P[P_M], P[P_I], P[P_HALF], P[P_RS], P[P_VEPS],
                               P[P_H])
    return wl, wr, v, r


@njit(cache=True, inline="always", error_model="numpy")
def _miss(X: np.ndarray, U: np.ndarray, P: np.ndarray, k: int, upl: float,  # pragma: no cover
          upr: float, d: np.ndarray, f: np.ndarray) -> float:
    """The period's miss of the logged state k+1 under residuals d, into f; its largest."""
    y = coupled_period(X[k, 0], X[k, 1], X[k, 2], X[k, 3], U[k, 0], U[k, 1], upl, upr, d[0],
                       d[1], d[2], d[3], P)
    worst = 0.0
    for q in range(4):
        f[q] = y[q] - X[k + 1, q]
        worst = max(worst, abs(f[q]))
    return worst if not math.isnan(worst) else math.inf


@njit(cache=True, nogil=True, error_model="numpy")
def _invert(X: np.ndarray, U: np.ndarray, P: np.ndarray, D: np.ndarray,  # pragma: no cover
            defect: np.ndarray, E: np.ndarray, anchor: bool) -> None:
    """Damped Newton per period, from the previous period's residuals, with a finite-difference
    Jacobian (the map is nearly affine in the residuals; the slip's regularisation has kinks,
    so a full step may overshoot: halve it until the miss shrinks). Once the miss is at
    rounding the Jacobian is kept and steps are taken while they still help. With ``anchor``
    (states that are estimates, `invert_mean`) a period that cannot reach X[k+1] moves X[k+1]
    to where its best residuals lead (defect[k] then holds the miss, E[k] is 0)."""
    n = X.shape[0]
    d = np.zeros(4)
    d_best = np.zeros(4)
    dn = np.zeros(4)
    e = np.zeros(4)
    jac = np.zeros((4, 4))
    f = np.zeros(4)
    fn = np.zeros(4)
    g = np.zeros(4)
    for k in range(n - 1):
        upl = U[k - 1, 0] if k > 0 else U[k, 0]
        upr = U[k - 1, 1] if k > 0 else U[k, 1]
        worst = _miss(X, U, P, k, upl, upr, d, f)
        best = worst
        d_best[:] = d
        have_jac = False
        stalls = 0
        for _ in range(MAX_NEWTON):
            if not (worst > 0.0):  # the model's period gives the logged state to the bit
                break
            if (not have_jac) | (worst > 1e-9):
                for q in range(4):
                    hq = 1e-6 * max(1.0, abs(d[q]))
                    e[:] = d
                    e[q] += hq
                    _miss(X, U, P, k, upl, upr, e, g)
                    for p in range(4):
                        jac[p, q] = (g[p] - f[p]) / hq
                have_jac = True
            step = np.linalg.solve(jac, f)
            lam = 1.0
            wn = math.inf
            for _ in range(30):
                dn[:] = d - lam * step
                wn = _miss(X, U, P, k, upl, upr, dn, fn)
                if (wn < worst) | (worst <= 1e-9):
                    break
                lam *= 0.5
            d[:] = dn
            f[:] = fn
            worst = wn
            if worst < best:
                best = worst
                d_best[:] = d
                stalls = 0
            else:
                stalls += 1
                if stalls >= 3:
                    break
        d[:] = d_best
        D[k] = d
        defect[k] = best
        # what is left is rounding (u − d rounds at the command's last bit, coarser than the
        # state's), or a stalled Newton's miss below DEFECT_TOL: the exact float difference to
        # the logged state (Sterbenz), so that period + E[k] gives the logged state to the bit
        _miss(X, U, P, k, upl, upr, d, f)
        if anchor & (best >= DEFECT_TOL):
            for q in range(4):
                X[k + 1, q] += f[q]
                E[k, q] = 0.0
            continue
        for q in range(4):
            E[k, q] = -f[q] if best < DEFECT_TOL else 0.0
    D[n - 1] = D[n - 2] if n > 1 else d
    defect[n - 1] = 0.0


def invert(states: np.ndarray, commands: np.ndarray, plant: CoupledPlant, dt: float
           ) -> tuple[np.ndarray, float]:
    """Residuals (N, 4) — d_L, d_R [V], R [V], Mz [V·m] — that make the discrete model
    reproduce ``states`` (N, 4: ω_L, ω_R, v, r) under ``commands`` (N, 2: u_L, u_R), and the
    largest defect left [state units] (Newton until the period's miss stops shrinking, at
    rounding: about 1e-15 relative; a large defect means a step the model cannot reproduce at
    all, e.g. a non-finite state)."""
    D, defect, _ = invert_exact(states, commands, plant, dt)
    return D, defect


def invert_many(states: np.ndarray, commands: np.ndarray,
                plants: Sequence[CoupledPlant | None], dt: float
                ) -> list[tuple[np.ndarray, float] | None]:
    """`invert` of the same states and commands on each of ``plants`` (None for a None plant),
    in order: the inversions run side by side on threads (numba's thread count; the compiled
    inversion releases the GIL), each one exactly as `invert` alone."""
    X = np.ascontiguousarray(states, dtype=np.float64)
    U = np.ascontiguousarray(commands, dtype=np.float64)

    def one(p: CoupledPlant | None) -> tuple[np.ndarray, float] | None:
        return None if p is None else invert(X, U, p, dt)

    return side_by_side(one, [(p,) for p in plants])


def invert_exact(states: np.ndarray, commands: np.ndarray, plant: CoupledPlant, dt: float
                 ) -> tuple[np.ndarray, float, np.ndarray]:
    """`invert`, plus the rounding left per period (N, 4) [state units]: the exact float
    difference between the logged state and the period's (a few ulps; the residuals enter as
    ``u − d``, which rounds at the command's last bit, coarser than the state's). Adding it
    after each period (`coupled_period` + E[k], as the replay kernels do) gives the logged
    states to the bit, so a closed-loop replay of the logged controller meets its switches and
    dead zones where the log did (AITSM's fractional powers amplify one ulp near e = 0 by
    1e9 within a second)."""
    X = np.ascontiguousarray(states, dtype=np.float64)
    U = np.ascontiguousarray(commands, dtype=np.float64)
    D = np.zeros((X.shape[0], 4))
    E = np.zeros((X.shape[0], 4))
    defect = np.zeros(X.shape[0])
    _invert(X, U, plant.row(dt), D, defect, E, False)
    return D, float(defect.max()) if defect.size else 0.0, E


def invert_mean(states: np.ndarray, commands: np.ndarray, plant: CoupledPlant, dt: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """`invert_exact` for states that are estimates (a period-mean sensor's ω moved onto the
    samples, `trackan.engine.core.mean_sensor_states`): a period the model cannot reach moves
    the next state to where the period's best residuals lead (the controllers never see these
    states, only the sensor's value, which the engine fits to the log afterwards). Returns the
    states used, the residuals, the rounding per period and how many periods were moved."""
    X = np.array(states, dtype=np.float64, copy=True, order="C")
    U = np.ascontiguousarray(commands, dtype=np.float64)
    D = np.zeros((X.shape[0], 4))
    E = np.zeros((X.shape[0], 4))
    defect = np.zeros(X.shape[0])
    _invert(X, U, plant.row(dt), D, defect, E, True)
    return X, D, E, int(np.count_nonzero(defect >= DEFECT_TOL))


@njit(cache=True, error_model="numpy")
def _simulate(x0: np.ndarray, U: np.ndarray, D: np.ndarray, P: np.ndarray,  # pragma: no cover
              X: np.ndarray) -> None:
    wl, wr, v, r = x0[0], x0[1], x0[2], x0[3]
    for k in range(U.shape[0]):
        X[k, 0], X[k, 1], X[k, 2], X[k, 3] = wl, wr, v, r
        upl = U[k - 1, 0] if k > 0 else U[k, 0]
        upr = U[k - 1, 1] if k > 0 else U[k, 1]
        wl, wr, v, r = coupled_period(wl, wr, v, r, U[k, 0], U[k, 1], upl, upr, D[k, 0],
                                      D[k, 1], D[k, 2], D[k, 3], P)


def simulate(x0: np.ndarray, commands: np.ndarray, residuals: np.ndarray, plant: CoupledPlant,
             dt: float) -> np.ndarray:
    """The states (N, 4) of the discrete model from ``x0`` under ``commands`` (N, 2) and
    ``residuals`` (N, 4) (open loop)."""
    U = np.ascontiguousarray(commands, dtype=np.float64)
    X = np.zeros((U.shape[0], 4))
    _simulate(np.asarray(x0, dtype=np.float64), U,
              np.ascontiguousarray(residuals, dtype=np.float64), plant.row(dt), X)
    return X
