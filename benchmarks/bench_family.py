"""Prediction audit over FAMILIES of robots drawn at random, not one model.

For each member of a family (a robot drawn over realistic ranges) AITSM (tuned), SMC (Table 1)
and PID (tuned) really drive the same references; every log then goes through what
``trackan replay LOG --gains G.toml`` does (`trackan.analysis.analyse.analyse`, default
options), and each prediction is compared with that controller's own driven log (the truth is
``analyse(log).result.metrics.loc["logged"]``, as in ``bench_indep.py``).

Physics:

* ``indep``: `indep_robot` (plain Python, not trackan's simulator), extended here without
  editing it (`RobotX`, `drive_x`): right side's m, n, G off the left's, Coulomb friction in the
  gearbox and a command delay below one period;
* ``mujoco``: ``mujoco_robot`` beside this file (skipped with a printed line
  when the file or the ``mujoco`` package is missing).

One JSON line per (physics, member, log controller, target controller, side, metric) goes to
``--out`` (``kind: "prediction"``), plus ``kind: "ident"`` per (log, side), ``"analyse"`` per
analyse call (its wall time), ``"member"`` per member and ``"failure"`` for whatever raised.
NaN is written as the JSON token ``NaN`` (Python's ``json`` reads it back).

    python benchmarks/bench_family.py [--physics indep,mujoco] [--members 4] [--seed 1]
        [--duration 20] [--out family_records.jsonl]
    python benchmarks/bench_family.py --summarise family_records.jsonl [more.jsonl ...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))

import indep_robot as ir
from indep_robot import Robot

from trackan.analysis.analyse import analyse
from trackan.control import coerce_gains, make_step
from trackan.run import FieldRun, ImportReport, RunMeta, VehicleGeometry

GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "smc": {},  # Table 1
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}
CTRLS = tuple(GAINS)
SIDES = ("left", "right")
METRICS = ("rmse", "maxe", "tv_rate")
MJ_DIR = Path(__file__).parent
BAR = 0.15  # "within 15 % of the driven value"


# --------------------------------------------------------------------------------------------
# the independent robot, extended without editing indep_robot.py


@dataclass(frozen=True)
class RobotX(Robot):
    """`indep_robot.Robot` with what it lacks: the right drive's m, n and G off the left's by a
    factor ``1 + asym_*``, a gearbox Coulomb friction ``coul`` (volts, per side, smoothed sign
    over ``coul_w`` rad/s) and a command delay ``delay`` (seconds, below one period: the
    previous command stays on for the first ``delay`` of every period)."""

    asym_m: float = 0.0
    asym_n: float = 0.0
    asym_g: float = 0.0
    coul: tuple[float, float] = (0.0, 0.0)
    coul_w: float = 0.5
    delay: float = 0.0

    def drive_of(self, side: str) -> tuple[float, float, float]:
        """(m, n, G) of ``side``."""
        if side == "left":
            return self.m, self.n, self.gain
        return (self.m * (1 + self.asym_m), self.n * (1 + self.asym_n),
                self.gain * (1 + self.asym_g))

    def m_eff(self, side: str) -> float:
        """What a straight-driving log identifies as one track's inertia: m + G·M·r/2."""
        m, _, g = self.drive_of(side)
        return m + g * self.mass * self.radius / 2


def _deriv_x(x: list[float], u: tuple[float, float], fmax: float, k: float, rb: RobotX,
             dl: tuple[float, float, float], dr: tuple[float, float, float]) -> list[float]:
    wl, wr, ul, ur, v, r = x
    half = rb.gauge / 2
    fl = ir._thrust(wl, v - half * r, fmax, k, rb)
    fr = ir._thrust(wr, v + half * r, fmax, k, rb)
    weight = rb.mass * 9.81
    rroll = rb.c_rr * weight * math.tanh(v / 0.02)
    mturn = rb.mu_turn * weight * rb.length / 4 * math.tanh(r / 0.05)
    cl = rb.coul[0] * math.tanh(wl / rb.coul_w)
    cr = rb.coul[1] * math.tanh(wr / rb.coul_w)
    return [(ul - dl[1] * wl - dl[2] * fl - cl) / dl[0],
            (ur - dr[1] * wr - dr[2] * fr - cr) / dr[0],
            (u[0] - ul) / rb.lag, (u[1] - ur) / rb.lag,
            (fl + fr - rroll) / rb.mass,
            ((fr - fl) * half - mturn) / rb.yaw_inertia]


def drive_x(controller: str, gains: object, ref: dict[str, np.ndarray], *, rb: RobotX,
            seed: int = 0, dt: float = 0.01, geometry: bool = True) -> FieldRun:
    """`indep_robot.drive` on a `RobotX` (the same loop, sensors and log; with every extension
    zero it gives `indep_robot.drive`'s log to the last digit, see ``--selftest``)."""
    g = coerce_gains(controller, gains)
    ctl = {s: make_step(g, dt, rb.u_max) for s in SIDES}
    rng = np.random.default_rng(seed)
    n_steps = ref["left"].size
    nsub = round(dt / rb.h)
    h = dt / nsub
    nd = min(round(rb.delay / h), nsub)
    dl, dr = rb.drive_of("left"), rb.drive_of("right")
    x = [0.0] * 6
    dist = 0.0
    px = py = yaw = 0.0
    q = 2 * math.pi / (rb.cpr * rb.gear)
    counts = {"left": 0, "right": 0}
    angle = {"left": 0.0, "right": 0.0}
    prev_counts = dict(counts)
    rows = []
    dref = {s: np.gradient(ref[s], dt) for s in ref}
    u_prev = (0.0, 0.0)

    def f(xx: list[float], uu: tuple[float, float], fm: float, kk: float) -> list[float]:
        return _deriv_x(xx, uu, fm, kk, rb, dl, dr)

    for k in range(n_steps):
        meas = {}
        for i, s in enumerate(SIDES):
            counts[s] = math.floor(angle[s] / q)
            if rb.encoder == "counts":
                w_enc = (counts[s] - prev_counts[s]) * q / dt if k else 0.0
            else:
                w_enc = round(x[i] * dt / q) * q / dt
            prev_counts[s] = counts[s]
            meas[s] = w_enc + rb.omega_noise * rng.standard_normal()
        us = {}
        for s in SIDES:
            if k == 0:
                ctl[s].reset(meas[s] - ref[s][0])
            _, us[s] = ctl[s].step(meas[s], float(ref[s][k]), float(dref[s][k]))
        rows.append((k * dt, meas["left"], ref["left"][k], us["left"], meas["right"],
                     ref["right"][k], us["right"], x[4] + rb.v_noise * rng.standard_normal(),
                     x[5] + rb.gyro_noise * rng.standard_normal(), px, py))
        u_new = (us["left"], us["right"])
        for j in range(nsub):
            u = u_prev if j < nd else u_new
            fm, kk = rb.soil(dist)
            k1 = f(x, u, fm, kk)
            k2 = f([a + 0.5 * h * b for a, b in zip(x, k1, strict=True)], u, fm, kk)
            k3 = f([a + 0.5 * h * b for a, b in zip(x, k2, strict=True)], u, fm, kk)
            k4 = f([a + h * b for a, b in zip(x, k3, strict=True)], u, fm, kk)
            x = [a + h / 6 * (b + 2 * c + 2 * d + e)
                 for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)]
            angle["left"] += h * x[0]
            angle["right"] += h * x[1]
            dist += abs(x[4]) * h
            yaw += h * x[5]
            px += h * x[4] * math.cos(yaw)
            py += h * x[4] * math.sin(yaw)
        u_prev = u_new
    cols = ["t", "left.omega", "left.omega_ref", "left.u", "right.omega", "right.omega_ref",
            "right.u", "v", "yaw_rate", "x", "y"]
    df = pd.DataFrame(rows, columns=cols).set_index("t")
    geo = VehicleGeometry(sprocket_radius=rb.radius, track_gauge=rb.gauge,
                          track_length=rb.length) if geometry else VehicleGeometry()
    meta = RunMeta(source=f"indep:{controller}:{seed}", format="simulated", dt=dt, vehicle=geo,
                   import_report=ImportReport(derived=(f"independent robot {rb}",)))
    return FieldRun.from_frame(df, dt=dt, source=meta.source, meta=meta)


def draw_indep(rng: np.random.Generator) -> RobotX:
    """A random independent robot: m 0.02–0.10, n 0.6–1.6, electrical lag 1–5 ms, G 0.004–0.010
    V/N, r 0.07–0.12 m, gauge 0.4–0.6 m, contact length 0.4–0.7 m, mass 25–70 kg, soil from
    soft (F_max ≈ 0.45·W/2, K 45 mm, c_rr 0.09) to firm (0.75·W/2, 25 mm, 0.05), four patches
    every 2–5 m (F_max ×0.7–1.2, K ×0.7–1.7), cpr 512–4096 behind a 15–40 gear, each noise
    ×0.5–2; the right drive's m, n 0–15 % and G 0–10 % off the left's, Coulomb friction
    0.05–0.5 V per side, command delay 0–2 ms. Draws needing more than 16 V for 0.55 m/s on the
    flat are redrawn (the references reach ~1.5× that on the outer track)."""
    base = Robot()
    while True:
        mass = rng.uniform(25, 70)
        r = rng.uniform(0.07, 0.12)
        gauge = rng.uniform(0.4, 0.6)
        length = rng.uniform(0.4, 0.7)
        firm = rng.uniform(0, 1)
        half_w = mass * 9.81 / 2
        coul = rng.uniform(0.05, 0.5)
        rb = replace(
            RobotX(), m=rng.uniform(0.02, 0.10), n=rng.uniform(0.6, 1.6),
            lag=rng.uniform(0.001, 0.005), gain=rng.uniform(0.004, 0.010), radius=r,
            gauge=gauge, length=length, mass=mass,
            yaw_inertia=mass * (length ** 2 + gauge ** 2) / 12 * rng.uniform(1.0, 1.5),
            fmax=half_w * (0.45 + 0.3 * firm) * rng.uniform(0.9, 1.1),
            shear_k=(0.045 - 0.02 * firm) * rng.uniform(0.9, 1.1),
            c_rr=(0.09 - 0.04 * firm) * rng.uniform(0.9, 1.1), mu_turn=rng.uniform(0.25, 0.4),
            patch_every=rng.uniform(2, 5),
            patch_fmax=(1.0, *(float(v) for v in rng.uniform(0.7, 1.2, 3))),
            patch_k=(1.0, *(float(v) for v in rng.uniform(0.7, 1.7, 3))),
            cpr=int(rng.choice((512, 1024, 2048, 4096))), gear=rng.uniform(15, 40),
            omega_noise=base.omega_noise * rng.uniform(0.5, 2),
            v_noise=base.v_noise * rng.uniform(0.5, 2),
            gyro_noise=base.gyro_noise * rng.uniform(0.5, 2),
            asym_m=rng.uniform(-0.15, 0.15), asym_n=rng.uniform(-0.15, 0.15),
            asym_g=rng.uniform(-0.1, 0.1), coul=(coul, coul * rng.uniform(0.8, 1.2)),
            delay=rng.uniform(0, 0.002))
        volts = max(rb.drive_of(s)[1] * 0.55 / r + rb.coul[i]
                    + rb.drive_of(s)[2] * rb.c_rr * half_w for i, s in enumerate(SIDES))
        if volts < 16.0:
            return rb


def _describe_indep(rb: RobotX) -> str:
    d = asdict(rb)
    d.pop("notes", None)
    return json.dumps({k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()})


# --------------------------------------------------------------------------------------------
# physics back ends: (draw, references, drive, truth(rb, side) -> dict, describe)


@dataclass(frozen=True)
class Physics:
    name: str
    draw: Callable[[np.random.Generator], Any]
    references: Callable[..., dict[str, np.ndarray]]
    drive: Callable[..., FieldRun]
    truth: Callable[[Any, str], dict[str, float]]
    describe: Callable[[Any], str]


def _indep_truth(rb: RobotX, side: str) -> dict[str, float]:
    m, n, g = rb.drive_of(side)
    return {"m": m, "n": n, "m_eff": rb.m_eff(side), "G": g,
            "coulomb_V": rb.coul[SIDES.index(side)], "delay_s": rb.delay, "lag_s": rb.lag}


def physics_indep() -> Physics:
    return Physics("indep", draw_indep, lambda d, rb: ir.references(d, rb=rb),
                   lambda c, g, ref, rb, seed: drive_x(c, g, ref, rb=rb, seed=seed),
                   _indep_truth, _describe_indep)


def physics_mujoco() -> Physics | str:
    """The MuJoCo back end, or why not (one line)."""
    f = MJ_DIR / "mujoco_robot.py"
    if not f.exists():
        return f"mujoco: skipped, {f} does not exist"
    try:
        import mujoco  # noqa: F401
    except ImportError as err:
        return f"mujoco: skipped, the mujoco package is not installed ({err})"
    if str(MJ_DIR) not in sys.path:
        sys.path.append(str(MJ_DIR))
    try:
        import mujoco_robot as mr
    except Exception as err:
        return f"mujoco: skipped, importing {f} failed: {type(err).__name__}: {err}"

    def truth(rb: Any, side: str) -> dict[str, float]:
        m, n = mr.effective_drive(rb, side)
        out = {"m": float(m), "n": float(n)}
        for name, fn in (("m_eff", "m_eff"), ("G", "load_gain"), ("coulomb_V", "coulomb_volts")):
            if hasattr(mr, fn):
                out[name] = float(getattr(mr, fn)(rb, side))
        out["delay_s"] = float(getattr(rb, "delay", math.nan))
        return out

    def describe(rb: Any) -> str:
        return rb.describe() if hasattr(rb, "describe") else repr(rb)

    return Physics("mujoco", mr.draw, lambda d, rb: mr.references(d, rb=rb),
                   lambda c, g, ref, rb, seed: mr.drive(c, g, ref, rb=rb, seed=seed),
                   truth, describe)


# --------------------------------------------------------------------------------------------
# one member


def _f(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def _s(x: Any) -> str | None:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return None
    return str(x)


def _err_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"


def _ident(an: Any, side: str) -> dict[str, Any]:
    out: dict[str, Any] = {"plant_model": an.plant_model, "plant_source": an.plant_source}
    p = an.plant.get(side)
    out["one_track_m"] = _f(p.m) if p is not None else math.nan
    out["one_track_n"] = _f(p.n) if p is not None else math.nan
    cp, cf = an.coupled_plant, an.coupled_fit
    if cp is not None:
        d = cp.drive(side)
        out["coupled_m"], out["coupled_n"] = _f(d.m), _f(d.n)
        out["coupled_lag_s"] = _f(getattr(cp, "lag", math.nan))
    else:
        out["coupled_m"] = out["coupled_n"] = math.nan
    if cf is not None:
        out["coupled_status"] = {k: str(v) for k, v in cf.status.items()
                                 if k.startswith(f"{side}.")}
        out["coupled_verdict"] = str(getattr(cf, "verdict", ""))
        try:
            out["coupled_m_eff"] = _f(cf.m_eff[side][0])
        except (KeyError, TypeError, IndexError, AttributeError):
            out["coupled_m_eff"] = math.nan
    else:
        out["coupled_status"], out["coupled_verdict"], out["coupled_m_eff"] = None, None, math.nan
    return out


def run_member(ph: Physics, member: int, seed: int, duration: float,
               emit: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    """Draw, drive, analyse and compare one member; every failure is emitted and skipped."""
    t_mem = time.perf_counter()
    base = {"physics": ph.name, "member": member, "seed": seed}
    rng = np.random.default_rng([seed, member])
    times: dict[str, float] = {}
    try:
        rb = ph.draw(rng)
        ref = ph.references(duration, rb)
    except Exception as err:
        emit({**base, "kind": "failure", "stage": "draw", "error": _err_line(err),
              "trace": traceback.format_exc(limit=3)})
        return {"wall_s": time.perf_counter() - t_mem, "failed": ["draw"], "times": times}
    emit({**base, "kind": "robot", "robot": ph.describe(rb)})
    failed: list[str] = []
    runs: dict[str, FieldRun] = {}
    for i, c in enumerate(CTRLS):
        t0 = time.perf_counter()
        try:
            runs[c] = ph.drive(c, GAINS[c], ref, rb, seed * 1000 + member * 10 + i)
        except Exception as err:
            failed.append(f"drive {c}")
            emit({**base, "kind": "failure", "stage": f"drive {c}", "error": _err_line(err),
                  "trace": traceback.format_exc(limit=3)})
        times[f"drive {c}"] = time.perf_counter() - t0
    ans: dict[str, Any] = {}
    for c, run in runs.items():
        t0 = time.perf_counter()
        try:
            ans[c] = analyse(run, controllers=CTRLS, gains=GAINS)
            if ans[c].result is None:
                raise RuntimeError("analyse gave no replay result: " + "; ".join(ans[c].notes))
        except Exception as err:
            ans.pop(c, None)
            failed.append(f"analyse {c}")
            emit({**base, "kind": "failure", "stage": f"analyse {c}", "error": _err_line(err),
                  "trace": traceback.format_exc(limit=3)})
        wall = time.perf_counter() - t0
        times[f"analyse {c}"] = wall
        emit({**base, "kind": "analyse", "log": c, "wall_s": wall, "ok": c in ans,
              "plant_model": getattr(ans.get(c), "plant_model", None),
              "notes": list(ans[c].notes) if c in ans else None})
    truth = {c: a.result.metrics.loc["logged"] for c, a in ans.items()}
    for logc, an in ans.items():
        res = an.result
        for side in SIDES:
            idn = _ident(an, side)
            true = ph.truth(rb, side)
            emit({**base, "kind": "ident", "log": logc, "side": side, **idn,
                  **{f"true_{k}": v for k, v in true.items()}})
            pr = sorted(CTRLS, key=lambda c, s=side: _f(res.metrics.loc[(c, s), "rmse"]))
            tr = (sorted(CTRLS, key=lambda c, s=side: _f(truth[c].loc[s, "rmse"]))
                  if all(c in truth for c in CTRLS) else None)
            emit({**base, "kind": "ranking", "log": logc, "side": side, "predicted": pr,
                  "driven": tr, "right": None if tr is None else pr == tr})
            for c in CTRLS:
                row = res.metrics.loc[(c, side)]
                for k in METRICS:
                    pred = _f(row[k])
                    lo = _f(row[f"{k}_lo"]) if f"{k}_lo" in row.index else math.nan
                    hi = _f(row[f"{k}_hi"]) if f"{k}_hi" in row.index else math.nan
                    tv = _f(truth[c].loc[side, k]) if c in truth else math.nan
                    has = math.isfinite(lo) and math.isfinite(hi)
                    emit({**base, "kind": "prediction", "log": logc, "target": c, "side": side,
                          "metric": k, "cross": c != logc, "pred": pred, "lo": lo, "hi": hi,
                          "truth": tv,
                          "rel_err": abs(pred - tv) / max(abs(tv), 1e-12)
                          if math.isfinite(tv) else math.nan,
                          "inside": (lo <= tv <= hi) if has and math.isfinite(tv) else None,
                          "rel_width": (hi - lo) / max(abs(pred), 1e-12) if has else math.nan,
                          "interval_note": _s(row.get("interval_note")),
                          "verdict_pred": _s(row.get("verdict")),
                          "verdict_truth": _s(truth[c].loc[side, "verdict"])
                          if c in truth else None,
                          "plant_model": an.plant_model,
                          "ident": idn, "true": true})
    wall = time.perf_counter() - t_mem
    emit({**base, "kind": "member", "wall_s": wall, "times": times, "failed": failed})
    return {"wall_s": wall, "failed": failed, "times": times}


# --------------------------------------------------------------------------------------------
# summary


def _pct(xs: Iterable[float]) -> tuple[str, str]:
    v = [x for x in xs if math.isfinite(x)]
    if not v:
        return "    –", "    –"
    return f"{100 * np.median(v):6.1f}", f"{100 * np.max(v):6.1f}"


def _share(hits: list[bool]) -> str:
    return f"{sum(hits)}/{len(hits)} ({100 * sum(hits) / len(hits):3.0f} %)" if hits else "–"


def summarise(recs: list[dict[str, Any]], title: str) -> None:
    preds = [r for r in recs if r["kind"] == "prediction"]
    members = {(r["physics"], r["seed"], r["member"]) for r in recs if r["kind"] == "member"}
    fails = [r for r in recs if r["kind"] == "failure"]
    print(f"\n== {title}: {len(members)} members, {len(preds)} predictions, "
          f"{len(fails)} failures ==")
    cross = [r for r in preds if r["cross"] and math.isfinite(r["truth"])]
    selfp = [r for r in preds if not r["cross"] and math.isfinite(r["truth"])]
    print(f"  {'metric':8s} {'cross med %':>11s} {'worst %':>8s} {'self worst %':>12s} "
          f"{'≤15 % or inside':>18s} {'90 % cover':>16s} {'med width %':>11s} "
          f"{'no interval':>14s}")
    for k in METRICS:
        ce = [r["rel_err"] for r in cross if r["metric"] == k]
        se = [r["rel_err"] for r in selfp if r["metric"] == k]
        med, worst = _pct(ce)
        _, sworst = _pct(se)
        rows = [r for r in cross if r["metric"] == k]
        ok = [r["rel_err"] <= BAR or bool(r["inside"]) for r in rows]
        cov = [bool(r["inside"]) for r in rows if r["inside"] is not None]
        wid = [r["rel_width"] for r in rows if math.isfinite(r["rel_width"])]
        noint = [r["inside"] is None for r in rows]
        print(f"  {k:8s} {med:>11s} {worst:>8s} {sworst:>12s} {_share(ok):>18s} "
              f"{_share(cov):>16s} "
              f"{(f'{100 * np.median(wid):.0f}' if wid else '–'):>11s} {_share(noint):>14s}")
    rk = [r["right"] for r in recs if r["kind"] == "ranking" and r["right"] is not None]
    print(f"  RMSE ranking right per (log, side): {_share(rk)}")
    if cross:
        w = max((r for r in cross if r["metric"] == "rmse"), key=lambda r: r["rel_err"],
                default=None)
        if w is not None:
            print(f"  worst RMSE: {100 * w['rel_err']:.1f} % ({w['physics']} member "
                  f"{w['member']} log {w['log']} → {w['target']} {w['side']}: predicted "
                  f"{w['pred']:.4f} [{w['lo']:.4f}, {w['hi']:.4f}], drove {w['truth']:.4f}; "
                  f"plant {w['plant_model']})")
    ids = [r for r in recs if r["kind"] == "ident"]
    models: dict[str, int] = {}
    for r in ids:
        models[r["plant_model"]] = models.get(r["plant_model"], 0) + 1
    print(f"  plant used per (log, side): {models}")
    for lab, key, tkey in (("one-track m vs m_eff", "one_track_m", "true_m_eff"),
                           ("one-track m vs m", "one_track_m", "true_m"),
                           ("one-track n vs n", "one_track_n", "true_n"),
                           ("coupled m vs m", "coupled_m", "true_m"),
                           ("coupled m (m: ok) vs m", "coupled_m", "true_m"),
                           ("coupled m_eff vs m_eff", "coupled_m_eff", "true_m_eff"),
                           ("coupled n vs n", "coupled_n", "true_n")):
        e = [abs(r[key] - r[tkey]) / abs(r[tkey]) for r in ids
             if math.isfinite(_f(r.get(key))) and math.isfinite(_f(r.get(tkey)))
             and ("ok)" not in lab
                  or (r.get("coupled_status") or {}).get(f"{r['side']}.m") == "ok")]
        if e:
            med, worst = _pct(e)
            print(f"  ident {lab:22s} median {med} %, worst {worst} % (n={len(e)})")
        else:
            print(f"  ident {lab:22s} –")
    an = [r["wall_s"] for r in recs if r["kind"] == "analyse"]
    mw = [r["wall_s"] for r in recs if r["kind"] == "member"]
    if an:
        print(f"  analyse wall time: median {np.median(an):.1f} s, max {np.max(an):.1f} s "
              f"({len(an)} calls); members total {sum(mw):.0f} s")
    for r in (r for r in recs if r["kind"] == "member"):
        t = ", ".join(f"{k} {v:.0f}" for k, v in r["times"].items())
        print(f"  member {r['physics']} {r['member']} (seed {r['seed']}): {r['wall_s']:.0f} s "
              f"({t} s)")
    nt = sum(1 for r in preds if not math.isfinite(r["truth"]))
    if nt:
        print(f"  predictions without a driven truth (its drive or analyse failed): {nt}")
    notes = [r for r in cross if r["interval_note"]]
    print(f"  cross predictions with an interval_note: {len(notes)}/{len(cross)}")
    for r in fails:
        print(f"  FAILURE {r['physics']} member {r['member']} {r['stage']}: {r['error']}")


# --------------------------------------------------------------------------------------------


def selftest() -> None:
    """`drive_x` with every extension zero gives `indep_robot.drive`'s log."""
    rb0 = Robot()
    ref = ir.references(2.0, rb=rb0)
    a = ir.drive("pid", GAINS["pid"], ref, rb=rb0, seed=3).data
    b = drive_x("pid", GAINS["pid"], ref, rb=RobotX(), seed=3).data
    diff = float(np.nanmax(np.abs(a.to_numpy() - b.to_numpy())))
    print(f"selftest: drive_x vs indep_robot.drive, largest difference {diff:.3g}")
    if diff != 0.0:
        raise SystemExit(1)


def _load(paths: list[str]) -> list[dict[str, Any]]:
    out = []
    for p in paths:
        with Path(p).open() as fh:
            out.extend(json.loads(line) for line in fh if line.strip())
    return out


def _report(recs: list[dict[str, Any]]) -> None:
    names = list(dict.fromkeys(r["physics"] for r in recs))
    for ph in names:
        summarise([r for r in recs if r["physics"] == ph], ph)
    if len(names) > 1:
        summarise(recs, "overall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--physics", default="indep", help="comma list of indep, mujoco")
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--out", default="family_records.jsonl")
    ap.add_argument("--summarise", nargs="+", metavar="JSONL",
                    help="only print the summary of existing record files")
    ap.add_argument("--selftest", action="store_true",
                    help="check drive_x against indep_robot.drive and stop")
    a = ap.parse_args()
    if a.selftest:
        selftest()
        return
    if a.summarise:
        _report(_load(a.summarise))
        return
    t0 = time.perf_counter()
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    recs: list[dict[str, Any]] = []
    with out.open("w") as fh:
        def emit(r: dict[str, Any]) -> None:
            recs.append(r)
            fh.write(json.dumps(r, default=str) + "\n")
            fh.flush()

        for name in a.physics.split(","):
            ph: Physics | str
            if name == "indep":
                ph = physics_indep()
            elif name == "mujoco":
                ph = physics_mujoco()
            else:
                ph = f"{name}: skipped, unknown physics (indep, mujoco)"
            if isinstance(ph, str):
                print(ph)
                continue
            for i in range(a.members):
                r = run_member(ph, i, a.seed, a.duration, emit)
                t = ", ".join(f"{k} {v:.0f} s" for k, v in r["times"].items())
                print(f"{ph.name} member {i}: {r['wall_s']:.0f} s ({t})"
                      + (f"; FAILED {r['failed']}" if r["failed"] else ""), flush=True)
    print(f"records: {out} ({len(recs)} lines), total {time.perf_counter() - t0:.0f} s")
    _report(recs)


if __name__ == "__main__":
    main()
