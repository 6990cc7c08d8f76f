"""Prediction audit on a robot model that is not trackan's (`indep_robot.py`).

Each of AITSM (tuned), SMC (Table 1) and PID (tuned) really drives the same references on the
same soil; every log then goes through what ``trackan replay LOG --gains G.toml`` does
(`trackan.analysis.analyse.analyse`: identify, choose the plant, replay all three), and each
prediction is compared with the controller's own driven log. Printed: the median and worst
relative error of the cross-controller RMSE, MAXE and tv_rate predictions, the self-replay
error, the ranking per (log, side), the share of predictions within 20 % (RMSE) / 30 %
(tv_rate) or inside their interval when the replay gives one, the intervals' median width, and
the identified m, n of every log and side.

    python benchmarks/bench_indep.py [--duration 40] [--soils firm,soft]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

from indep_robot import Robot, drive, references

from trackan.analysis.analyse import analyse

GAINS = {"aitsm": {"k1": 0.5, "k2": 2.0, "lambda0": 5.0, "eta2": 10.0},
         "smc": {},  # Table 1
         "pid": {"kp": 2.0, "ki": 20.0, "kd": 0.01}}
CTRLS = tuple(GAINS)
SOILS = {"firm": Robot(), "soft": Robot(fmax=110.0, shear_k=0.045, c_rr=0.09)}


def _rel(p: float, t: float) -> float:
    return abs(p - t) / max(abs(t), 1e-12)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--soils", default="firm,soft")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--plant-model", default="auto", choices=("auto", "one-track"),
                    help="the replay's plant (auto: coupled when the log allows)")
    ap.add_argument("--encoder", default="counts", choices=("counts", "sampled"),
                    help="ω from counts differenced per period, or sampled on the count grid")
    ap.add_argument("--cases", action="store_true", help="print every prediction")
    ap.add_argument("--no-body", action="store_true",
                    help="drop v, yaw rate and x, y from the logs (the one-track fallback)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    err: dict[str, list[float]] = {"rmse": [], "maxe": [], "tv_rate": []}
    selfe: list[float] = []
    rank: list[bool] = []
    ok: dict[str, list[bool]] = {"rmse": [], "tv_rate": []}
    cover: dict[str, list[bool]] = {"rmse": [], "maxe": [], "tv_rate": []}
    width: list[float] = []
    worst = (0.0, "")
    idents: list[str] = []
    plants: set[str] = set()
    for soil in a.soils.split(","):
        rb = replace(SOILS[soil], encoder=a.encoder)
        ref = references(a.duration, rb=rb)
        runs = {c: drive(c, GAINS[c], ref, rb=rb, seed=a.seed + i) for i, c in enumerate(CTRLS)}
        if a.no_body:
            for r in runs.values():
                body = [x for x in ("v", "yaw_rate", "x", "y", "yaw") if x in r.data.columns]
                r.data = r.data.drop(columns=body)
        an = {c: analyse(runs[c], controllers=CTRLS, gains=GAINS, plant_model=a.plant_model)
              for c in CTRLS}
        truth = {c: an[c].result.metrics.loc["logged"] for c in CTRLS}
        for logc in CTRLS:
            res = an[logc].result
            plants.add(f"{an[logc].plant_source}/{getattr(res, 'plant_model', 'one-track')}")
            cp, cf = an[logc].coupled_plant, an[logc].coupled_fit
            for s in ("left", "right"):
                if cp is not None:
                    st = cf.status.get(f"{s}.m", "?")
                    me = cf.m_eff[s][0]
                    idents.append(f"{soil:5s} {logc:6s} {s:5s} coupled m {cp.drive(s).m:.4f} "
                                  f"({st}), m_eff {me:.4f}, n {cp.drive(s).n:.4f} "
                                  f"({cf.status.get(f'{s}.n', '?')}), dead time "
                                  f"{cp.lag * 1e3:.2f} ms")
                p = an[logc].plant.get(s)
                if p is not None:
                    idents.append(f"{soil:5s} {logc:6s} {s:5s} one-track m {p.m:.4f} "
                                  f"n {p.n:.4f}")
            for side in ("left", "right"):
                pr = sorted(CTRLS, key=lambda c: res.metrics.loc[(c, side), "rmse"])
                tr = sorted(CTRLS, key=lambda c: truth[c].loc[side, "rmse"])
                rank.append(pr == tr)
                for c in CTRLS:
                    row = res.metrics.loc[(c, side)]
                    e = {k: _rel(float(row[k]), float(truth[c].loc[side, k])) for k in err}
                    if c == logc:
                        selfe.append(e["rmse"])
                        continue
                    for k, errs in err.items():
                        errs.append(e[k])
                    if a.cases:
                        print(f"  {soil:5s} log {logc:6s} → {c:6s} {side:5s} rmse "
                              f"{float(row['rmse']):.4f} drove "
                              f"{float(truth[c].loc[side, 'rmse']):.4f} ({100 * e['rmse']:+.1f} % "
                              f"abs) [{float(row.get('rmse_lo', math.nan)):.4f}, "
                              f"{float(row.get('rmse_hi', math.nan)):.4f}], "
                              f"tv {float(row['tv_rate']):.3g} drove "
                              f"{float(truth[c].loc[side, 'tv_rate']):.3g}")
                    for k, hits in cover.items():
                        if f"{k}_lo" in row.index and math.isfinite(float(row[f"{k}_lo"])):
                            hits.append(float(row[f"{k}_lo"]) <= float(truth[c].loc[side, k])
                                        <= float(row[f"{k}_hi"]))
                    for k, lim in (("rmse", 0.2), ("tv_rate", 0.3)):
                        inside = False
                        if f"{k}_lo" in row.index and math.isfinite(float(row[f"{k}_lo"])):
                            lo, hi = float(row[f"{k}_lo"]), float(row[f"{k}_hi"])
                            inside = lo <= float(truth[c].loc[side, k]) <= hi
                            width.append((hi - lo) / max(float(row[k]), 1e-12))
                        ok[k].append(e[k] <= lim or inside)
                    if e["rmse"] > worst[0]:
                        worst = (e["rmse"], f"{soil} log {logc} → {c} {side}: predicted "
                                 f"{float(row['rmse']):.4f}, drove "
                                 f"{float(truth[c].loc[side, 'rmse']):.4f}")
    print(f"bench_indep: soils {a.soils}, encoder {a.encoder}, {a.duration:g} s, plants used "
          f"{sorted(plants)} ({time.perf_counter() - t0:.0f} s)")
    for k, errs in err.items():
        print(f"  {k:8s} cross-controller error median {100 * np.median(errs):6.1f} %, "
              f"worst {100 * np.max(errs):6.1f} %")
    print(f"  self-replay RMSE error worst {100 * max(selfe):.2f} %")
    print(f"  ranking right {sum(rank)} of {len(rank)} (log, side)")
    for k, v in ok.items():
        print(f"  {k:8s} within bar or inside interval: {sum(v)} of {len(v)}")
    for k, hits in cover.items():
        if hits:
            print(f"  {k:8s} 90 % interval covers the driven value: {sum(hits)} of {len(hits)}")
    print(f"  interval median width: {100 * np.median(width):.0f} % of the value" if width
          else "  intervals: none given")
    print(f"  worst: {100 * worst[0]:.1f} % ({worst[1]})")
    print("  identified (truth m 0.043, n 1.025, m_eff = m + M·r_s/2 = 0.0584 on both sides):")
    for line in idents:
        print("   ", line)


if __name__ == "__main__":
    main()
