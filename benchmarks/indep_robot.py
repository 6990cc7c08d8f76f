"""A second robot model, written apart from `trackan.analysis.simulate`, to check predictions
against.

trackan's own simulator and its replay share their author's assumptions; agreement between them
is necessary, not sufficient. This model shares none of trackan's physics code: it is written
here in plain Python from the textbook equations, with choices that differ on purpose:

* drives ``m·dω/dt = u_e − n·ω − G·F`` with the armature voltage ``u_e`` behind a first-order
  electrical lag (τ_e = 2 ms), integrated by classical RK4 on 0.25 ms steps;
* thrust from Janosi's closed form with the exponential,
  ``F = F_max·(1 − K/(s·L)·(1 − e^(−s·L/K)))``, slip ``s = 1 − v_t/(r·ω)`` driving and
  ``r·ω/v_t − 1`` braking (regularised at standstill), F_max and K changing in patches along the
  distance travelled (a smooth step every few metres);
* a 50 kg body with yaw inertia, rolling resistance (c_rr·W per track, smoothed sign) and a
  turning-resistance moment (μ_t·W·L/4, smoothed sign of the yaw rate);
* sensors: an incremental encoder (counts per period, CPR behind a gear) plus white noise on ω;
  odometry speed and a gyro with noise;
* references fixed per side (straights, turns, speed waves), the same for every controller.

The controllers are trackan's own plain-Python step objects (`trackan.control.make_step`):
they are what is being predicted, not part of the robot.

    from indep_robot import Robot, drive, references
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

import trackan as ta
from trackan.control import coerce_gains, make_step
from trackan.run import FieldRun, ImportReport, RunMeta, VehicleGeometry


@dataclass(frozen=True)
class Robot:
    """The robot's physics and sensors (SI; volts for the drive)."""

    m: float = 0.043  # drive inertia [V·s²/rad]
    n: float = 1.025  # drive damping [V·s/rad]
    lag: float = 0.002  # electrical lag [s]
    gain: float = 0.0065  # G: drive load per newton of thrust [V/N]
    radius: float = 0.095  # sprocket radius [m]
    gauge: float = 0.48  # track gauge [m]
    length: float = 0.55  # contact length [m]
    mass: float = 50.0  # [kg]
    yaw_inertia: float = 2.9  # [kg·m²]
    fmax: float = 170.0  # F_max per track [N] (c·A + W/2·tanφ)
    shear_k: float = 0.025  # Janosi K [m]
    c_rr: float = 0.06  # rolling resistance per unit weight
    mu_turn: float = 0.35  # turning-resistance coefficient
    patch_every: float = 3.0  # [m] between soil changes
    patch_fmax: tuple[float, ...] = (1.0, 0.75, 1.15, 0.85)
    patch_k: tuple[float, ...] = (1.0, 1.6, 0.8, 1.3)
    cpr: int = 1024  # encoder counts per motor revolution
    gear: float = 20.0
    omega_noise: float = 0.01  # [rad/s]
    v_noise: float = 0.01  # [m/s]
    gyro_noise: float = 0.004  # [rad/s]
    h: float = 0.00025  # integration step [s]
    #: "counts": ω from encoder counts differenced per period (the mean over the last period);
    #: "sampled": the instantaneous ω rounded to the same count grid
    encoder: str = "counts"
    u_max: float = 24.0
    notes: tuple[str, ...] = field(default=())

    def soil(self, dist: float) -> tuple[float, float]:
        """F_max [N] and K [m] at distance ``dist``: patches with 0.5 m smooth transitions."""
        x = dist / self.patch_every
        i = int(x) % len(self.patch_fmax)
        j = (i + 1) % len(self.patch_fmax)
        f = min(max((x - int(x) - 0.8) / 0.2, 0.0), 1.0)  # blend over the last 20 %
        f = f * f * (3 - 2 * f)
        fm = self.patch_fmax[i] + f * (self.patch_fmax[j] - self.patch_fmax[i])
        kk = self.patch_k[i] + f * (self.patch_k[j] - self.patch_k[i])
        return self.fmax * fm, self.shear_k * kk


def _thrust(w: float, vt: float, fmax: float, k: float, rb: Robot) -> float:
    """Janosi's closed form on the slip of a track [N]."""
    vw = rb.radius * w
    eps = 0.03
    # driving (or standstill): over the track's speed; braking (the ground is faster): the ground's
    s = (vw - vt) / max(abs(vw) if abs(vw) >= abs(vt) else abs(vt), eps)
    j = abs(s) * rb.length / k
    shape = 1.0 - (1.0 - math.exp(-j)) / j if j > 1e-9 else j / 2.0
    return math.copysign(fmax * shape, s)


def _deriv(x: list[float], u: tuple[float, float], fmax: float, k: float, rb: Robot
           ) -> list[float]:
    wl, wr, ul, ur, v, r = x[0], x[1], x[2], x[3], x[4], x[5]
    half = rb.gauge / 2
    fl = _thrust(wl, v - half * r, fmax, k, rb)
    fr = _thrust(wr, v + half * r, fmax, k, rb)
    weight = rb.mass * 9.81
    rroll = rb.c_rr * weight * math.tanh(v / 0.02)
    mturn = rb.mu_turn * weight * rb.length / 4 * math.tanh(r / 0.05)
    return [(ul - rb.n * wl - rb.gain * fl) / rb.m,
            (ur - rb.n * wr - rb.gain * fr) / rb.m,
            (u[0] - ul) / rb.lag, (u[1] - ur) / rb.lag,
            (fl + fr - rroll) / rb.mass,
            ((fr - fl) * half - mturn) / rb.yaw_inertia]


def references(duration: float = 40.0, dt: float = 0.01, speed: float = 0.55, rb: Robot = Robot()
               ) -> dict[str, np.ndarray]:
    """Per-side references: a ramp, straights with speed waves, a left and a right turn, a stop,
    every 25 s (not the schedule of `trackan.analysis.simulate.wave_reference`)."""
    t = np.arange(round(duration / dt)) * dt
    ph = np.mod(t, 25.0)
    v = speed * np.clip(ph / 3.0, 0, 1)
    v = v * (1 + 0.2 * np.sin(2 * np.pi * 0.3 * ph) * ((ph > 4) & (ph < 9)))
    v = v * (1 + 0.12 * np.sin(2 * np.pi * 0.9 * ph) * ((ph > 15) & (ph < 18)))
    v = np.where(ph > 22.0, speed * np.clip((24.0 - ph) / 2.0, 0, 1), v)
    kappa = np.where((ph > 9) & (ph < 13), 1 / 1.2, 0.0)
    kappa = np.where((ph > 18) & (ph < 21), -1 / 2.0, kappa)
    half = rb.gauge / 2
    return {"left": v * (1 - kappa * half) / rb.radius, "right": v * (1 + kappa * half) / rb.radius}


def drive(controller: str, gains: object, ref: dict[str, np.ndarray], *, rb: Robot = Robot(),
          seed: int = 0, dt: float = 0.01, geometry: bool = True) -> FieldRun:
    """Drive ``controller`` with ``gains`` on the references and log what the robot's sensors
    see, as a FieldRun (``geometry``: write the robot's geometry into the run's metadata)."""
    g = coerce_gains(controller, gains)
    ctl = {s: make_step(g, dt, rb.u_max) for s in ("left", "right")}
    rng = np.random.default_rng(seed)
    n_steps = ref["left"].size
    nsub = round(dt / rb.h)
    h = dt / nsub
    x = [0.0] * 6
    dist = 0.0
    px = py = yaw = 0.0
    q = 2 * math.pi / (rb.cpr * rb.gear)  # wheel angle per count [rad]
    counts = {"left": 0, "right": 0}
    angle = {"left": 0.0, "right": 0.0}
    prev_counts = dict(counts)
    rows = []
    dref = {s: np.gradient(ref[s], dt) for s in ref}
    for k in range(n_steps):
        meas = {}
        for i, s in enumerate(("left", "right")):
            counts[s] = math.floor(angle[s] / q)
            if rb.encoder == "counts":
                w_enc = (counts[s] - prev_counts[s]) * q / dt if k else 0.0
            else:
                w_enc = round(x[i] * dt / q) * q / dt
            prev_counts[s] = counts[s]
            meas[s] = w_enc + rb.omega_noise * rng.standard_normal()
        us = {}
        for s in ("left", "right"):
            if k == 0:
                ctl[s].reset(meas[s] - ref[s][0])
            _, us[s] = ctl[s].step(meas[s], float(ref[s][k]), float(dref[s][k]))
        rows.append((k * dt, meas["left"], ref["left"][k], us["left"], meas["right"],
                     ref["right"][k], us["right"], x[4] + rb.v_noise * rng.standard_normal(),
                     x[5] + rb.gyro_noise * rng.standard_normal(), px, py))
        u = (us["left"], us["right"])
        for _ in range(nsub):
            fm, kk = rb.soil(dist)
            k1 = _deriv(x, u, fm, kk, rb)
            k2 = _deriv([a + 0.5 * h * b for a, b in zip(x, k1, strict=True)], u, fm, kk, rb)
            k3 = _deriv([a + 0.5 * h * b for a, b in zip(x, k2, strict=True)], u, fm, kk, rb)
            k4 = _deriv([a + h * b for a, b in zip(x, k3, strict=True)], u, fm, kk, rb)
            x = [a + h / 6 * (b + 2 * c + 2 * d + e)
                 for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)]
            angle["left"] += h * x[0]
            angle["right"] += h * x[1]
            dist += abs(x[4]) * h
            yaw += h * x[5]
            px += h * x[4] * math.cos(yaw)
            py += h * x[4] * math.sin(yaw)
    cols = ["t", "left.omega", "left.omega_ref", "left.u", "right.omega", "right.omega_ref",
            "right.u", "v", "yaw_rate", "x", "y"]
    df = pd.DataFrame(rows, columns=cols).set_index("t")
    geo = VehicleGeometry(sprocket_radius=rb.radius, track_gauge=rb.gauge,
                          track_length=rb.length) if geometry else VehicleGeometry()
    meta = RunMeta(source=f"indep:{controller}:{seed}", format="simulated", dt=dt, vehicle=geo,
                   import_report=ImportReport(derived=(f"independent robot {rb}",)))
    return FieldRun.from_frame(df, dt=dt, source=meta.source, meta=meta)


if __name__ == "__main__":  # a smoke run
    import time

    t0 = time.perf_counter()
    ref = references(20.0)
    run = drive("pid", {"kp": 2.0, "ki": 20.0, "kd": 0.01}, ref)
    print(f"{time.perf_counter() - t0:.1f} s", run.data.describe().T[["mean", "std", "max"]])
    print(ta.replay(run, ["pid"], gains={"pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}).metrics)
