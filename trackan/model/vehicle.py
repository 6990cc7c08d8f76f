"""A planar skid-steer tracked vehicle on soft soil, and pure-pursuit path following.

The vehicle (`VehicleParams`, TR400-like defaults, stated not measured) moves with ground speed
v and yaw rate r, without side slip. Each track's thrust comes from the terrain model through
its own slip, and its reaction loads that side's drive:

    slip_i   = (r_s·ω_i − v_i) / max(|r_s·ω_i|, |v_i|, v_eps)      v_{L,R} = v ∓ r·B/2
    F_i      = tractive_effort(slip_i, W/2, b, L, soil)
    m·dv/dt  = F_L + F_R − (Rc_L + Rc_R)·tanh(v/v_eps)
    J·dr/dt  = (F_R − F_L)·B/2 − M_r(R)·tanh(r/r_eps),   R = v/r  (Wong's turning resistance)
    d_i      = load_gain·F_i    [V]   (the drive load: sprocket torque F_i·r_s, scaled into volts)

``v_eps`` regularises the slip at standstill (a common device, stated so). The drive of each
side is `trackan.model.drive` (m, n) with that load. Pure pursuit (`PurePursuit`) turns a path
into a speed and a curvature, hence the wheel-speed references
``ω_ref,{L,R} = v·(1 ∓ κ·B/2)/r_s`` (paper Fig. 1d).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trackan.model.terrain import (
    SoilParams,
    compaction_resistance,
    sinkage,
    tractive_effort,
    turning_resistance,
)
from trackan.run import VehicleGeometry

__all__ = ["G", "PurePursuit", "VehicleParams", "VehicleState", "path_l", "path_u",
           "vehicle_step"]

G = 9.81


class _FromGeometry:
    """A read-only attribute that is the geometry's field of the same name."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> float:
        return float(getattr(obj.geometry, self.name))


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Vehicle and drive-coupling parameters (TR400-like defaults, assumptions).

    Attributes:
        mass: vehicle mass [kg]. yaw_inertia: [kg·m²].
        geometry: sprocket radius, track gauge, length and width (`trackan.run.VehicleGeometry`,
            the one record of them; also exposed as properties here).
        load_gain: drive load per newton of track force [V/N].
        mu_max: turning-resistance coefficient at R → 0 [–].
        v_eps: slip regularisation speed [m/s]. r_eps: yaw-rate smoothing [rad/s].
    """

    mass: float = 50.0
    yaw_inertia: float = 2.5
    geometry: VehicleGeometry = field(default_factory=VehicleGeometry)
    load_gain: float = 0.008
    mu_max: float = 0.5
    v_eps: float = 0.2
    r_eps: float = 0.02

    track_gauge = _FromGeometry()  # B [m]
    track_length = _FromGeometry()  # L [m]
    track_width = _FromGeometry()  # b [m]
    sprocket_radius = _FromGeometry()  # r_s [m]

    @property
    def weight(self) -> float:
        """Vehicle weight [N]."""
        return self.mass * G

    def __repr__(self) -> str:
        g = self.geometry
        return (f"VehicleParams(mass={self.mass!r}, yaw_inertia={self.yaw_inertia!r}, "
                f"track_gauge={g.track_gauge!r}, track_length={g.track_length!r}, "
                f"track_width={g.track_width!r}, sprocket_radius={g.sprocket_radius!r}, "
                f"load_gain={self.load_gain!r}, mu_max={self.mu_max!r}, v_eps={self.v_eps!r}, "
                f"r_eps={self.r_eps!r})")


@dataclass(slots=True)
class VehicleState:
    """Planar pose and velocities: x, y [m], heading psi [rad], v [m/s], r [rad/s]."""

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0
    v: float = 0.0
    r: float = 0.0


def _slip(omega: float, v_side: float, vp: VehicleParams) -> float:
    vt = vp.sprocket_radius * omega
    return (vt - v_side) / max(abs(vt), abs(v_side), vp.v_eps)


def track_forces(state: VehicleState, omega_l: float, omega_r: float, vp: VehicleParams,
                 s: SoilParams) -> tuple[float, float, float, float]:
    """(F_left, F_right, slip_left, slip_right) for the current state and track speeds."""
    half = vp.track_gauge / 2
    w_side = vp.weight / 2
    sl = _slip(omega_l, state.v - state.r * half, vp)
    sr = _slip(omega_r, state.v + state.r * half, vp)
    fl = float(tractive_effort(sl, w_side, vp.track_width, vp.track_length, s))
    fr = float(tractive_effort(sr, w_side, vp.track_width, vp.track_length, s))
    return fl, fr, sl, sr


def vehicle_step(state: VehicleState, f_l: float, f_r: float, vp: VehicleParams, s: SoilParams,
                 dt: float) -> VehicleState:
    """Advance the vehicle by dt under track forces f_l, f_r (semi-implicit Euler)."""
    w_side = vp.weight / 2
    rc = 2 * compaction_resistance(w_side, vp.track_width, vp.track_length, s)
    dv = (f_l + f_r - rc * math.tanh(state.v / vp.v_eps)) / vp.mass
    radius = abs(state.v) / max(abs(state.r), 1e-9)
    mr = turning_resistance(vp.weight, vp.track_length, radius, vp.track_gauge, vp.mu_max)
    dr = ((f_r - f_l) * vp.track_gauge / 2 - mr * math.tanh(state.r / vp.r_eps)) / vp.yaw_inertia
    v = state.v + dt * dv
    r = state.r + dt * dr
    psi = state.psi + dt * r
    return VehicleState(state.x + dt * v * math.cos(psi), state.y + dt * v * math.sin(psi), psi,
                        v, r)


def static_sinkage(vp: VehicleParams, s: SoilParams) -> float:
    """Static sinkage [m] of each track under half the vehicle weight."""
    return sinkage(vp.weight / 2, vp.track_width, vp.track_length, s)


# -- paths -------------------------------------------------------------------------------------


def _densify(points: list[tuple[float, float]], step: float = 0.05) -> np.ndarray:
    out = [points[0]]
    for (x0, y0), (x1, y1) in itertools.pairwise(points):
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step))
        for k in range(1, n + 1):
            out.append((x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n))
    return np.asarray(out)


def _arc(cx: float, cy: float, rad: float, a0: float, a1: float, n: int = 60
         ) -> list[tuple[float, float]]:
    return [(cx + rad * math.cos(a), cy + rad * math.sin(a)) for a in np.linspace(a0, a1, n)]


def path_l(straight1: float = 20.0, straight2: float = 15.0, radius: float = 3.0) -> np.ndarray:
    """An L-shaped path [m]: east, a 90° left turn of the given radius, north."""
    pts = [(0.0, 0.0), (straight1, 0.0)]
    pts += _arc(straight1, radius, radius, -math.pi / 2, 0.0)[1:]
    pts += [(straight1 + radius, radius + straight2)]
    return _densify(pts)


def path_u(straight: float = 15.0, radius: float = 3.0) -> np.ndarray:
    """A U-shaped path [m]: east, a 180° left turn, back west (lanes 2·radius apart)."""
    pts = [(0.0, 0.0), (straight, 0.0)]
    pts += _arc(straight, radius, radius, -math.pi / 2, math.pi / 2)[1:]
    pts += [(0.0, 2 * radius)]
    return _densify(pts)


@dataclass
class PurePursuit:
    """Pure-pursuit follower of a polyline path.

    Attributes:
        path: (N, 2) points [m].
        lookahead: look-ahead distance [m].
        speed: cruise speed [m/s]; accel: ramp-up [m/s²]; slow_down: distance over which the
            speed falls to zero at the end [m].
    """

    path: np.ndarray
    lookahead: float = 1.0
    speed: float = 0.6
    accel: float = 0.3
    slow_down: float = 2.0

    def __post_init__(self) -> None:
        seg = np.hypot(*np.diff(self.path, axis=0).T)
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self._i = 0

    @property
    def length(self) -> float:
        """Path length [m]."""
        return float(self._s[-1])

    def cross_track(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest path point [m]."""
        return float(np.min(np.hypot(self.path[:, 0] - x, self.path[:, 1] - y)))

    def command(self, st: VehicleState, t: float) -> tuple[float, float, bool]:
        """(speed [m/s], curvature [1/m], done) for the current pose at time t."""
        lo, hi = self._i, min(self._i + 200, len(self.path))
        d = np.hypot(self.path[lo:hi, 0] - st.x, self.path[lo:hi, 1] - st.y)
        self._i = lo + int(np.argmin(d))
        s_here = self._s[self._i]
        remaining = self.length - s_here
        target = int(np.searchsorted(self._s, s_here + self.lookahead))
        tx, ty = self.path[min(target, len(self.path) - 1)]
        alpha = math.atan2(ty - st.y, tx - st.x) - st.psi
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        ld = max(math.hypot(tx - st.x, ty - st.y), 1e-6)
        kappa = 2.0 * math.sin(alpha) / ld
        v = min(self.speed, self.accel * t, self.speed * remaining / self.slow_down)
        done = remaining < 0.05 or (remaining < 0.3 and v < 0.02)
        return max(v, 0.0), kappa, done
