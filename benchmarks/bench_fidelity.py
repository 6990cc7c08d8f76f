"""Counterfactual fidelity on the simulator: does a replay on controller A's log predict what
controller B does when it really drives?

For each path (its per-side references, fixed in advance so every controller gets the same
ones), soil (one of them patchy: F_max and K change along the way) and sensor setting (noise and
quantisation on, or off), each of AITSM, SMC and PID really drives (trackan's own simulator: two
drives with a 2 ms motor lag, Bekker/Janosi thrust on slip, the vehicle's body), and every log
is replayed with all three controllers. The prediction of (log A, controller B, side) is the
replay's metric; the truth is B's own driven log. Printed, for the default load (the smoothed
Savitzky–Golay estimate, ``disturbance="reconstructed"``) and the exact residual of the
replay's own discrete model (``"exact"``) side by side in one run: the median and worst
relative error of RMSE, MAXE and tv_rate over the cross-controller predictions, the ranking of
the three controllers (by RMSE) right per (log, side), and the self-replay error (A on A's log).

The one-track rows use the nominal drive, which is the simulator's drive: what they measure is
the load model alone, not identification. The coupled row is ``--plant-model auto`` end to end
(`trackan.analysis.analyse.analyse`: the coupled plant identified from the log, the logged
controller found, the loop's dead time estimated from the log, intervals), so it also carries the
identification's errors; its interval coverage is printed. The fallback row is the same on
the log without the body's signals (v, yaw rate, pose): the one-track plant with its fast
dynamics calibrated from the log (`trackan.identify.one_track.calibrate_one_track`) on the exact
residual, with intervals. This is trackan's own simulator, not an
independent robot: agreement here is necessary, not sufficient.

    python benchmarks/bench_fidelity.py [--duration 40] [--quick]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

import trackan as ta
from trackan.analysis.analyse import analyse
from trackan.analysis.simulate import SensorModel, SoilPatches, simulate_field_run, wave_reference

GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "smc": None,  # Table 1
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}
CTRLS = tuple(GAINS)
BODY = ("v", "yaw_rate", "x", "y", "yaw")
LOADS = {"one-track, smoothed load": "reconstructed", "one-track, exact residual": "exact",
         "one-track fallback (no v)": "no-body",
         "coupled (--plant-model auto)": "pipeline"}


def _references(path: str, duration: float) -> dict[str, np.ndarray]:
    if path == "waves":
        return wave_reference(duration)
    run = simulate_field_run(path, "sandy-loam", "pid", gains=GAINS["pid"],
                             noise=SensorModel.none(), seed=0, duration=duration)
    return {s: run.side(s, "omega_ref") for s in ("left", "right")}


def _drive(ref: dict[str, np.ndarray], soil: str, ctrl: str, noisy: bool, seed: int
           ) -> ta.FieldRun:
    patches = SoilPatches() if soil == "patchy" else None
    base = "sandy-loam" if soil == "patchy" else soil
    return simulate_field_run("L", base, ctrl, gains=GAINS[ctrl],
                              noise=None if noisy else SensorModel.none(), seed=seed,
                              reference=ref, motor_lag=0.002, patches=patches)


def _rel(pred: float, true: float) -> float:
    return abs(pred - true) / max(abs(true), 1e-12)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--quick", action="store_true", help="one path, one soil (a smoke run)")
    a = ap.parse_args()
    paths = ("L",) if a.quick else ("L", "waves")
    soils = ("sandy-loam",) if a.quick else ("sandy-loam", "dry-sand", "patchy")
    t0 = time.perf_counter()
    err: dict[str, dict[str, list[float]]] = {k: {"rmse": [], "maxe": [], "tv_rate": []}
                                              for k in LOADS}
    selfe: dict[str, list[float]] = {k: [] for k in LOADS}
    rank_ok: dict[str, list[bool]] = {k: [] for k in LOADS}
    worst: dict[str, tuple[float, str]] = {k: (0.0, "") for k in LOADS}
    cover: dict[str, dict[str, list[bool]]] = {k: {"rmse": [], "tv_rate": []} for k in LOADS}
    widths: dict[str, list[float]] = {k: [] for k in LOADS}
    for path, soil, noisy in itertools.product(paths, soils, (False, True)):
        ref = _references(path, a.duration)
        runs = {c: _drive(ref, soil, c, noisy, seed=3) for c in CTRLS}
        truth = {c: ta.replay(runs[c], [c], gains={c: GAINS[c]} if GAINS[c] else None
                              ).metrics.loc["logged"] for c in CTRLS}
        for logc, (label, dist) in itertools.product(CTRLS, LOADS.items()):
            if dist == "pipeline":  # `trackan replay LOG --gains G.toml --plant-model auto`
                res = analyse(runs[logc], controllers=CTRLS, plant_model="auto",
                              gains={c: g or {} for c, g in GAINS.items()}).result
            elif dist == "no-body":  # the same on the log without the body's v, yaw rate
                bare = runs[logc].data.drop(columns=[c for c in BODY
                                                     if c in runs[logc].data.columns])
                res = analyse(ta.FieldRun.from_frame(bare, dt=runs[logc].dt, source="no-body",
                                                     meta=runs[logc].meta),
                              controllers=CTRLS, plant_model="auto",
                              gains={c: g or {} for c, g in GAINS.items()}).result
            else:
                res = ta.replay(runs[logc], list(CTRLS),
                                gains={c: g for c, g in GAINS.items() if g}, disturbance=dist)
            for side in ("left", "right"):
                pred_rank = sorted(CTRLS, key=lambda c: res.metrics.loc[(c, side), "rmse"])
                true_rank = sorted(CTRLS, key=lambda c: truth[c].loc[side, "rmse"])
                rank_ok[label].append(pred_rank == true_rank)
                for c in CTRLS:
                    e = {k: _rel(float(res.metrics.loc[(c, side), k]),
                                 float(truth[c].loc[side, k])) for k in err[label]}
                    if c == logc:
                        selfe[label].append(e["rmse"])
                        continue
                    for k, v in e.items():
                        err[label][k].append(v)
                    row = res.metrics.loc[(c, side)]
                    for k, hits in cover[label].items():
                        if f"{k}_lo" in row.index and np.isfinite(float(row[f"{k}_lo"])):
                            tv = float(truth[c].loc[side, k])
                            hits.append(float(row[f"{k}_lo"]) <= tv <= float(row[f"{k}_hi"]))
                            widths[label].append((float(row[f"{k}_hi"]) - float(row[f"{k}_lo"]))
                                                 / max(float(row[k]), 1e-12))
                    if e["rmse"] > worst[label][0]:
                        worst[label] = (e["rmse"], f"{path}/{soil}/{'noisy' if noisy else 'clean'}"
                                        f" log {logc} → {c} {side}")
    print(f"bench_fidelity: {len(paths)} path(s) × {len(soils)} soil(s) × 3 logged controllers "
          f"× noise off/on, {a.duration:g} s each, motor lag 2 ms "
          f"({time.perf_counter() - t0:.0f} s)")
    head = f"{'load':24s} {'RMSE med/worst':>16s} {'MAXE med/worst':>16s} " \
           f"{'tv_rate med/worst':>18s} {'ranking right':>14s} {'self-replay worst':>18s}"
    print(head)
    for label in LOADS:
        cells = [f"{100 * np.median(err[label][k]):5.1f}/{100 * np.max(err[label][k]):6.1f} %"
                 for k in ("rmse", "maxe", "tv_rate")]
        r = rank_ok[label]
        print(f"{label:24s} {cells[0]:>16s} {cells[1]:>16s} {cells[2]:>18s} "
              f"{sum(r):>6d} of {len(r):<5d} {100 * max(selfe[label]):16.2e} %")
    for label in LOADS:
        print(f"worst RMSE prediction, {label}: {100 * worst[label][0]:.1f} % ({worst[label][1]})")
    for label in LOADS:
        if widths[label]:
            print(f"90 % intervals, {label}: " + ", ".join(
                f"{k} covers the driven value in {sum(v)} of {len(v)}"
                for k, v in cover[label].items()) + f"; median width "
                f"{100 * np.median(widths[label]):.0f} % of the value")


if __name__ == "__main__":
    main()
