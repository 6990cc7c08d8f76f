"""Replay speed, side by side in one run: controller-steps per second and ratios.

    python benchmarks/bench_replay.py [--sets 10000] [--seconds 600] [--repeat 3]

For AITSM, PID and ardupilot-wrc (ArduPilot's wheel-rate controller; no python-control
model of it), on the same 100 Hz reference and load:

* plain Python: a lean loop of the same step over lists (one gain set, metrics only, the
  power forms of `trackan.control._pow`), written out here as a user would;
* python-control: `control.input_output_response` on an equivalent discrete-time
  `NonlinearIOSystem` (plant + controller states, dt = 0.01 s), on a short span, scaled;
* trackan `replay` with one gain set (traces on);
* trackan `replay_batch` with N gain sets × the full span on every core (metrics only), on
  the one-track plant and on the coupled plant (`trackan.model.plant.CoupledPlant`: both sides
  and the body; controller-steps = sets × 2 sides × steps), side by side.

Medians of ``--repeat`` runs; the first call of each kernel (numba compile or cache load) is
excluded. Needs the ``dev`` extras (python-control).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import pandas as pd
from _timing import timed

import trackan as ta
from trackan.analysis.plant_choice import COUPLED_SUBSTEPS
from trackan.analysis.simulate import reference_profile
from trackan.control._pow import mode_of, pow_of
from trackan.model.plant import CoupledPlant


def _plain_aitsm(g: Any, ref: list[float], dref: list[float], dist: list[float], a: float,
                 b: float, dt: float, u_max: float) -> float:
    m1, m2, m3 = (mode_of(g.mu1), mode_of(g.mu2), mode_of(g.mu3))
    w = ref[0]
    lam, ei, d0, d1 = g.lambda0, 0.0, 0.0, 0.0
    se = 0.0
    for k in range(len(ref)):
        e = w - ref[k]
        ae = abs(e)
        sg = 1.0 if e > 0 else (-1.0 if e < 0 else 0.0)
        eid = (g.k1 * pow_of(ae, g.mu1, m1) + g.k2 * pow_of(ae, g.mu2, m2)) * sg
        s = e + lam * ei
        a_s = abs(s)
        ss = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
        u = g.n0 * w + g.m0 * (dref[k] - lam * eid - (d0 + d1 * abs(w)) * ss - g.xi1 * s
                               - g.xi2 * pow_of(a_s, g.mu3, m3) * ss)
        u = -u_max if u < -u_max else (u_max if u > u_max else u)
        if a_s >= g.eps1:
            d0 = min(d0 + dt * g.eta0 * a_s, g.d_max)
            d1 = min(d1 + dt * g.eta1 * a_s * abs(w), g.d_max)
        if a_s >= g.eps2:
            lam = min(max(lam - dt * g.eta2 * ei * s, g.lambda_min), g.lambda_max)
        ei += dt * eid
        w = a * w + b * (u - dist[k])
        se += e * e
    return se


def _plain_pid(g: Any, ref: list[float], dref: list[float], dist: list[float], a: float,
               b: float, dt: float, u_max: float) -> float:
    w = ref[0]
    integ, e_prev, se = 0.0, 0.0, 0.0
    for k in range(len(ref)):
        ep = ref[k] - w
        u = g.kp * ep + g.ki * integ + g.kd * (ep - e_prev) / dt
        if not ((u > u_max and ep > 0) or (u < -u_max and ep < 0)):
            integ += dt * ep
        u = -u_max if u < -u_max else (u_max if u > u_max else u)
        e_prev = ep
        w = a * w + b * (u - dist[k])
        se += ep * ep
    return se


def _plain_wrc(g: Any, ref: list[float], dref: list[float], dist: list[float], a: float,
               b: float, dt: float, u_max: float) -> float:
    """AC_PID as AP_WheelRateControl runs it, filters off (FLTT = FLTE = FLTD = 0)."""
    w = ref[0]
    integ, se, limited = 0.0, 0.0, False
    k_v = g.battery_v / 100.0
    for k in range(len(ref)):
        t = min(max(ref[k], -g.WRC_RATE_MAX), g.WRC_RATE_MAX)
        e = t - w
        if not limited or (integ > 0 > e) or (integ < 0 < e):
            integ = min(max(integ + e * g.WRC_RATE_I * dt, -g.WRC_RATE_IMAX), g.WRC_RATE_IMAX)
        out = g.WRC_RATE_P * e + integ + g.WRC_RATE_FF * t
        limited = out >= 100 or out <= -100
        u = min(max(out * k_v, -u_max), u_max)
        w = a * w + b * (u - dist[k])
        se += e * e
    return se


def _control_system(name: str, g: Any, plant: ta.DriveParams, dt: float, ref: np.ndarray,
                    dref: np.ndarray) -> Any:
    import control as ct

    a, b = plant.zoh(dt)

    if name == "aitsm":
        # states: ω, e_I, λ̂, D̂0, D̂1; input: load d and the step index k (for ω_d, dω_d/dt)
        def upd(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
            k = round(float(u[1]))
            w, ei, lam, d0, d1 = x
            e = w - ref[k]
            sg = np.sign(e)
            eid = (g.k1 * abs(e) ** g.mu1 + g.k2 * abs(e) ** g.mu2) * sg
            s = e + lam * ei
            ss = np.sign(s)
            dh = d0 + d1 * abs(w)
            v = g.n0 * w + g.m0 * (dref[k] - lam * eid - dh * ss - g.xi1 * s
                                   - g.xi2 * abs(s) ** g.mu3 * ss)
            v = min(max(v, -24.0), 24.0)
            z1 = abs(s) if abs(s) >= g.eps1 else 0.0
            z2 = s if abs(s) >= g.eps2 else 0.0
            return np.array([
                a * w + b * (v - u[0]), ei + dt * eid,
                min(max(lam - dt * g.eta2 * ei * z2, g.lambda_min), g.lambda_max),
                min(max(d0 + dt * g.eta0 * z1, 0.0), g.d_max),
                min(max(d1 + dt * g.eta1 * z1 * abs(w), 0.0), g.d_max),
            ])

        x0 = [ref[0], 0.0, g.lambda0, 0.0, 0.0]
    else:
        # states: ω, ∫e_p, e_p(previous)
        def upd(t: float, x: np.ndarray, u: np.ndarray, params: dict[str, Any]) -> np.ndarray:
            k = round(float(u[1]))
            w, integ, ep_prev = x
            ep = ref[k] - w
            v = g.kp * ep + g.ki * integ + g.kd * (ep - ep_prev) / dt
            clamp = g.anti_windup and ((v > 24 and ep > 0) or (v < -24 and ep < 0))
            v = min(max(v, -24.0), 24.0)
            return np.array([a * w + b * (v - u[0]), integ if clamp else integ + dt * ep, ep])

        x0 = [ref[0], 0.0, 0.0]

    sys = ct.NonlinearIOSystem(upd, lambda t, x, u, params: x[:1], inputs=2, outputs=1,
                               states=len(x0), dt=dt, name=name)
    return sys, x0


def bench(name: str, sets: int, seconds: float, repeat: int, substeps: int = 2
          ) -> dict[str, float]:
    dt = 0.01
    n = round(seconds / dt)
    t = np.arange(n) * dt
    ref = reference_profile(t)
    dref = np.gradient(ref, dt)
    load = 0.3 + 0.2 * np.sin(t)
    zeros = np.zeros(n)
    plant = ta.DriveParams.nominal()
    a, b = plant.zoh(dt)
    run = ta.FieldRun.from_frame(pd.DataFrame({"left.omega_ref": ref},
                                              index=pd.Index(t, name="t")))
    if name == "aitsm":
        g: Any = ta.AITSMGains(k1=0.5, k2=2.0, lambda0=5.0, eta2=10.0)
        rng = np.random.default_rng(0)
        table = pd.DataFrame({"k1": rng.uniform(0.1, 2.0, sets), "k2": rng.uniform(0.5, 4, sets),
                              "lambda0": rng.uniform(1, 10, sets), "eta2": 10.0})
        ref_loop = _plain_aitsm
    elif name == "ardupilot-wrc":
        g = ta.ArduPilotWRCGains(WRC_RATE_FF=4.0, WRC_RATE_P=8.0, WRC_RATE_I=60.0,
                                 WRC_RATE_IMAX=100.0, WRC_RATE_D=0.0, WRC_RATE_MAX=20.0)
        rng = np.random.default_rng(0)
        table = pd.DataFrame({"WRC_RATE_P": rng.uniform(1, 20, sets),
                              "WRC_RATE_I": rng.uniform(0, 80, sets),
                              "WRC_RATE_FF": rng.uniform(2, 6, sets), "WRC_RATE_D": 0.0,
                              "WRC_RATE_IMAX": 100.0, "WRC_RATE_MAX": 20.0})
        ref_loop = _plain_wrc
    else:
        g = ta.PIDGains(kd=0.0)
        rng = np.random.default_rng(0)
        table = pd.DataFrame({"kp": rng.uniform(1, 10, sets), "ki": rng.uniform(0, 3, sets),
                              "kd": 0.0})
        ref_loop = _plain_pid

    out: dict[str, float] = {}
    # plain Python (the oracle) on a shorter span, scaled
    n_py = min(n, 60_000)
    args = (list(ref[:n_py]), list(dref[:n_py]), list(load[:n_py]), a, b, dt, 24.0)
    out["plain Python loop (1 set)"] = n_py / timed(lambda: ref_loop(g, *args), repeat)
    # python-control on a short span
    import control as ct

    if name != "ardupilot-wrc":
        n_ct = min(2_000, n)
        sys, x0 = _control_system(name, g, plant, dt, ref, dref)
        U = np.vstack([load[:n_ct], np.arange(n_ct, dtype=float)])
        T = t[:n_ct]
        out["python-control input_output_response (1 set)"] = n_ct / timed(
            lambda: ct.input_output_response(sys, T, U, x0), max(1, repeat - 1))
    # trackan, one set with traces
    kw = dict(disturbance={"left": load}, noise={"left": zeros}, sides="left")
    ta.replay(run.window(0, 1), controllers=[name], gains={name: g},
              disturbance={"left": load[:101]}, sides="left")  # compile / load cache
    out["trackan replay (1 set, traces)"] = n / timed(
        lambda: ta.replay(run, controllers=[name], gains={name: g}, **kw), repeat)
    # trackan batch
    ta.replay_batch(run.window(0, 1), name, table.head(64), side="left",
                    disturbance={"left": load[:101]})
    el = timed(lambda: ta.replay_batch(run, name, table, side="left",
                                        disturbance={"left": load}), repeat)
    out[f"trackan replay_batch ({sets} sets)"] = sets * n / el
    out["_batch_seconds"] = el
    # the coupled plant: both sides of every set with the body, on the same references
    # (the right side's shifted), residuals given (the inversion is not what is timed)
    cols = {"left.omega_ref": ref, "right.omega_ref": 0.9 * ref + 0.3,
            "left.omega": ref, "right.omega": 0.9 * ref + 0.3}
    both = ta.FieldRun.from_frame(pd.DataFrame(cols, index=pd.Index(t, name="t")))
    cp = CoupledPlant(plant, plant, thrust_max=1.8, slip_scale=20.0, body_mass=0.4,
                      body_inertia=0.02, substeps=substeps)
    dist = {"left": load, "right": load, "R": 0.5 * load}
    ta.replay_batch(both.window(0, 1), name, table.head(64), plant=cp,
                    disturbance={k: v[:101] for k, v in dist.items()})
    el2 = timed(lambda: ta.replay_batch(both, name, table, plant=cp, disturbance=dist),
                repeat)
    out[f"trackan replay_batch coupled ({sets} sets × 2 sides, {substeps} substeps)"] = (
        2 * sets * n / el2)
    out["_coupled_seconds"] = el2
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", type=int, default=10_000)
    ap.add_argument("--seconds", type=float, default=600.0, help="run length [s] at 100 Hz")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--controllers", default="aitsm,pid,ardupilot-wrc")
    ap.add_argument("--substeps", type=int, default=COUPLED_SUBSTEPS,
                    help="the coupled plant's substeps per period (default: what trackan's "
                         "replays and sweeps of a log use)")
    args = ap.parse_args()
    import numba

    print(f"numba {numba.__version__}, threads {numba.get_num_threads()}; "
          f"{args.sets} sets × {round(args.seconds / 0.01)} steps; medians of {args.repeat}")
    for name in args.controllers.split(","):
        res = bench(name, args.sets, args.seconds, args.repeat, args.substeps)
        base = res["plain Python loop (1 set)"]
        print(f"\n{name.upper()}  (controller-steps/s, ratio to the plain-Python loop)")
        for k, v in res.items():
            if k.startswith("_"):
                continue
            print(f"  {k:<48} {v:12.3e}   ×{v / base:10.1f}")
        print(f"  batch wall time: {res['_batch_seconds']:.2f} s (one-track, one side), "
              f"{res['_coupled_seconds']:.2f} s (coupled, both sides)")


if __name__ == "__main__":
    main()
