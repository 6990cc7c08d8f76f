"""Fidelity probe: does a replay on the coupled plant predict what a controller does when it
really drives? (issue 13, item 1; a probe, not a test.)

    python benchmarks/probe_coupled.py [--path L] [--soil sandy-loam] [--seed 3] [--noise]

Logs: `simulate_field_run` drives AITSM (tuned), SMC (Table 1) and PID (tuned) on the same
references (those pure pursuit gave the AITSM run on the path). The coupled plant is chosen
close to the simulator's truth: its drives, body mass × `VehicleParams.load_gain` for M, yaw
inertia × load_gain for I, and T_max, κ fitted by least squares to the simulator's own thrust
(load_gain × Janosi on the soil) at the slips of the logs. For every (logged, replayed) pair
and side it prints the replayed RMSE and tv_rate on the coupled plant and on today's default
one-track replay (reconstructed load) against the driven values, and the relative errors;
then their medians and worsts.
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

import numpy as np
from scipy.optimize import least_squares

import trackan as ta
from trackan.analysis.simulate import SensorModel, simulate_field_run
from trackan.model import terrain
from trackan.model.plant import CoupledPlant, thrust
from trackan.model.vehicle import VehicleParams, VehicleState, track_forces

GAINS: dict[str, dict[str, Any]] = {
    "aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
    "smc": {},
    "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01},
}


def fit_plant(runs: list[ta.FieldRun], soil: str, vp: VehicleParams) -> tuple[CoupledPlant, float]:
    """The coupled plant near the simulator's truth; T_max, κ by least squares on the
    simulator's thrust at the logs' states. Returns it and the fit's relative RMS misfit."""
    s = terrain.soil(soil)
    half = vp.track_gauge / 2
    ws, vss, ts = [], [], []
    for run in runs:
        v = run.data["v"].to_numpy()
        r = run.data["yaw_rate"].to_numpy()
        for side, sg in (("left", -1.0), ("right", 1.0)):
            w = run.side(side, "omega")
            for k in range(0, w.size, 5):
                st = VehicleState(v=float(v[k]), r=float(r[k]))
                fl, fr, _, _ = track_forces(st, float(w[k]), float(w[k]), vp, s)
                ws.append(w[k])
                vss.append(v[k] + sg * half * r[k])
                ts.append(vp.load_gain * (fl if side == "left" else fr))
    W, VS, T = np.asarray(ws), np.asarray(vss), np.asarray(ts)

    def resid(p: np.ndarray) -> np.ndarray:
        return np.array([thrust.py_func(w, vs, p[0], p[1], vp.sprocket_radius, vp.v_eps)[0]
                         for w, vs in zip(W, VS, strict=True)]) - T

    f0 = vp.load_gain * terrain.max_thrust(vp.weight / 2, vp.track_width, vp.track_length, s)
    sol = least_squares(resid, [f0, vp.track_length / s.K], bounds=([1e-3, 0.1], [100, 1e3]))
    mis = float(np.sqrt(np.mean(sol.fun ** 2)) / np.sqrt(np.mean(T ** 2)))
    drive = ta.DriveParams.nominal()
    plant = CoupledPlant(drive, drive, thrust_max=float(sol.x[0]), slip_scale=float(sol.x[1]),
                         body_mass=vp.mass * vp.load_gain,
                         body_inertia=vp.yaw_inertia * vp.load_gain,
                         sprocket_radius=vp.sprocket_radius, track_gauge=vp.track_gauge,
                         slip_eps=vp.v_eps)
    return plant, mis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--path", default="L")
    ap.add_argument("--soil", default="sandy-loam")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--noise", action="store_true", help="the default sensors (else none)")
    ap.add_argument("--substeps", type=int, default=2, help="the coupled plant's substeps")
    args = ap.parse_args()
    sensors = SensorModel() if args.noise else SensorModel.none()
    vp = VehicleParams()
    first = simulate_field_run(args.path, args.soil, "aitsm", gains=GAINS["aitsm"],
                               noise=sensors, seed=args.seed)
    refs = {s: first.side(s, "omega_ref") for s in ("left", "right")}
    runs = {}
    # every controller on the same fixed references, AITSM too (under pure pursuit the
    # simulator's controllers get the reference's backward difference, the replay the central)
    for c in ("aitsm", "smc", "pid"):
        runs[c] = simulate_field_run(args.path, args.soil, c, gains=GAINS[c] or None,
                                     noise=sensors, seed=args.seed, reference=refs)
    plant, mis = fit_plant(list(runs.values()), args.soil, vp)
    plant = plant.with_(substeps=args.substeps)
    print(f"{args.path}/{args.soil}, seed {args.seed}, sensors "
          f"{'default' if args.noise else 'none'}; {first.duration:.1f} s per run")
    print(f"coupled plant: T_max {plant.thrust_max:.4g} V, κ {plant.slip_scale:.4g}, "
          f"M {plant.body_mass:.4g}, I {plant.body_inertia:.4g}, {plant.substeps} substeps; "
          f"thrust fit misfit "
          f"{100 * mis:.2g} % RMS")
    driven = {c: ta.replay(r, [c], gains={c: GAINS[c]}, plant=plant).metrics
              for c, r in runs.items()}
    errs: dict[str, dict[str, list[float]]] = {
        m: {"rmse": [], "tv_rate": []} for m in ("coupled", "one-track")}
    self_err: dict[str, list[float]] = {"coupled": [], "one-track": []}
    hdr = (f"{'logged':>6} {'replayed':>8} {'side':>5} | {'driven':>8} {'coupled':>8} "
           f"{'1-track':>8} | {'tv drv':>7} {'tv cpl':>7} {'tv 1trk':>7} | err% rmse cpl/1trk"
           f"   err% tv cpl/1trk")
    print(hdr)
    print("-" * len(hdr))
    for a, run in runs.items():
        res = {"coupled": ta.replay(run, list(GAINS), gains=GAINS, plant=plant).metrics,
               "one-track": ta.replay(run, list(GAINS), gains=GAINS).metrics}
        for b in GAINS:
            for side in ("left", "right"):
                d = driven[b].loc[("logged", side)]
                row = f"{a:>6} {b:>8} {side:>5} | {d['rmse']:8.4f} "
                row += " ".join(f"{res[m].loc[(b, side), 'rmse']:8.4f}" for m in res)
                row += f" | {d['tv_rate']:7.3f} "
                row += " ".join(f"{res[m].loc[(b, side), 'tv_rate']:7.3f}" for m in res)
                e_r = [100 * (res[m].loc[(b, side), "rmse"] / d["rmse"] - 1) for m in res]
                e_t = [100 * (res[m].loc[(b, side), "tv_rate"] / d["tv_rate"] - 1) for m in res]
                row += f" | {e_r[0]:+7.1f} {e_r[1]:+7.1f}    {e_t[0]:+7.1f} {e_t[1]:+7.1f}"
                print(row)
                for m, er, et in zip(res, e_r, e_t, strict=True):
                    if a == b:
                        self_err[m].append(abs(er))
                    else:
                        errs[m]["rmse"].append(abs(er))
                        errs[m]["tv_rate"].append(abs(et))
    print()
    for m in errs:
        r, t = errs[m]["rmse"], errs[m]["tv_rate"]
        print(f"{m:>9}: cross-controller |err| RMSE median {statistics.median(r):5.1f} % "
              f"worst {max(r):6.1f} %; tv_rate median {statistics.median(t):5.1f} % worst "
              f"{max(t):6.1f} %; self-replay RMSE worst {max(self_err[m]):.2g} %")


if __name__ == "__main__":
    main()
