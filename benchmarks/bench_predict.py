"""Do `trackan.predict.intervals`'s 90 % intervals cover what a controller really does, and at what
cost?

Coverage: per seed a drive-bench log (`trackan.analysis.simulate.drive_bench_run`: the one-track
model
with a known exogenous load is the truth there) of the logged controller (AITSM, `BENCH_GAINS`)
on the bench profile from a random phase, identified (`identify_drive`, ``load_model="drift"``:
what ``"auto"`` picks for the bench load), then SMC (Table 1) and PID (2, 20, 0.01) predicted
with intervals (`drive_draws`, the noise σ of the log, the self-replay of AITSM for the
model-error term), and really driven on the same references and load with another noise seed.
Printed per controller and metric: the share of intervals that hold the driven value (both
sides of every seed count), the median width (hi − lo) / value, the median |error| of the point
prediction, and the mean share of each term in the squared width. With honest intervals the
coverage is 0.9; with n intervals its binomial standard error is sqrt(0.09/n) (0.034 at
n = 80), more in effect since the sides and controllers of a seed share one log.

Cost: one prediction of 3 controllers × ``--draws`` draws on a ``--long`` s log, and the
per-draw replay both ways (one `replay` of the 3 controllers, or one `replay_batch` per
controller), in one run.

    python benchmarks/bench_predict.py [--seeds 20] [--duration 15] [--draws 40] [--long 60]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from benchmarks._timing import timed
from trackan.analysis.simulate import BENCH_GAINS, bench_noise, drive_bench_run, reference_profile
from trackan.control import PIDGains, SMCGains
from trackan.engine import replay, replay_batch
from trackan.identify import identify_drive
from trackan.metrics import compute_metrics
from trackan.predict.intervals import drive_draws, drive_point, predict

SIDES = ("left", "right")
GAINS: dict[str, Any] = {"aitsm": BENCH_GAINS, "smc": SMCGains(), "pid": PIDGains(2.0, 20.0, 0.01)}
PREDICTED = ("smc", "pid")
METRICS = ("rmse", "maxe", "tv_rate")
SIGMA = 0.005
DT = 0.01


def driven(controller: str, ref: dict[str, np.ndarray], seed: int, duration: float
           ) -> dict[str, dict[str, float]]:
    """side → metric of the plant's ω and the applied u when ``controller`` really drives."""
    run = drive_bench_run(duration, controller=controller, gains=GAINS[controller], seed=seed,
                          reference=ref, noise=SIGMA)
    nz = bench_noise(run.t.size, SIGMA, seed)
    out = {}
    for s in SIDES:
        m = compute_metrics(run.t, ref[s] - (run.side(s, "omega") - nz[s]), run.side(s, "u"),
                            dt=DT, u_max=24.0)
        out[s] = {k: float(getattr(m, k)) for k in METRICS}
    return out


def coverage(seeds: int, duration: float, draws: int, noise_draws: int) -> None:
    n = round(duration / DT)
    t = np.arange(n) * DT
    hit: dict[tuple[str, str], list[bool]] = {}
    width: dict[tuple[str, str], list[float]] = {}
    err: dict[tuple[str, str], list[float]] = {}
    share: dict[str, list[float]] = {"draws": [], "sensor": [], "model": []}
    for seed in range(seeds):
        start = np.random.default_rng(seed).uniform(0.0, 60.0)
        ref = {s: reference_profile(t + start, s) for s in SIDES}
        log = drive_bench_run(duration, controller="aitsm", seed=seed, reference=ref,
                              noise=SIGMA)
        fit = identify_drive(log, load_model="drift", hint=False)
        pr = predict(log, PREDICTED, GAINS, drive_draws(fit, draws, seed), noise=SIGMA,
                     noise_draws=noise_draws, point_plant=drive_point(fit),
                     logged=("aitsm", BENCH_GAINS), seed=seed)
        tm = pr.terms
        d2 = np.maximum(tm["draws_lo"], tm["draws_hi"]) ** 2
        tot = d2 + tm["sensor_shift"] ** 2 + tm["model"] ** 2
        ok = tot > 0
        share["draws"].append(float((d2[ok] / tot[ok]).mean()))
        share["sensor"].append(float((tm["sensor_shift"][ok] ** 2 / tot[ok]).mean()))
        share["model"].append(float((tm["model"][ok] ** 2 / tot[ok]).mean()))
        for c in PREDICTED:
            truth = driven(c, ref, 5000 + seed, duration)
            for s in SIDES:
                row = pr.metrics.loc[(c, s)]
                for m in METRICS:
                    key = (c, m)
                    hit.setdefault(key, []).append(
                        bool(row[f"{m}_lo"] <= truth[s][m] <= row[f"{m}_hi"]))
                    width.setdefault(key, []).append(
                        float((row[f"{m}_hi"] - row[f"{m}_lo"]) / row[m]))
                    err.setdefault(key, []).append(abs(float(row[m]) / truth[s][m] - 1))
    print(f"coverage of the 90 % intervals: {seeds} seeds × 2 sides, {duration:g} s logs, "
          f"{draws} draws, {noise_draws} doubled-noise pairs, σ = {SIGMA:g} rad/s")
    print(f"{'controller':<11}{'metric':<9}{'n':>4}{'coverage':>10}{'±se':>7}"
          f"{'med width':>11}{'med |err|':>11}")
    for m in METRICS:
        pooled = []
        for c in PREDICTED:
            h = hit[(c, m)]
            pooled += h
            print(f"{c:<11}{m:<9}{len(h):>4}{np.mean(h):>10.0%}{np.sqrt(0.09 / len(h)):>7.0%}"
                  f"{np.median(width[(c, m)]):>11.0%}{np.median(err[(c, m)]):>11.1%}")
        print(f"{'both':<11}{m:<9}{len(pooled):>4}{np.mean(pooled):>10.0%}"
              f"{np.sqrt(0.09 / len(pooled)):>7.0%}"
              f"{np.median([w for c in PREDICTED for w in width[(c, m)]]):>11.0%}")
    print("mean share of the squared width: " + ", ".join(
        f"{k} {np.mean(v):.0%}" for k, v in share.items()))


def cost(duration: float, draws: int, noise_draws: int, repeat: int) -> None:
    log = drive_bench_run(duration, controller="aitsm", seed=1, noise=SIGMA)
    fit = identify_drive(log, load_model="drift", hint=False)
    ds = drive_draws(fit, draws, 0)
    pt = drive_point(fit)
    ctl = ("aitsm", "smc", "pid")

    def loop_replay() -> None:
        for p in ds:
            replay(log, ctl, GAINS, plant=p, noise=SIGMA, logged=False)

    def loop_batch() -> None:
        for p in ds:
            for c in ctl:
                replay_batch(log, c, [GAINS[c]], plant=p, noise=SIGMA)

    def whole() -> None:
        predict(log, ctl, GAINS, ds, point_plant=pt, noise=SIGMA, noise_draws=noise_draws,
                logged=("aitsm", BENCH_GAINS))

    loop_replay()
    loop_batch()
    a, b = timed(loop_replay, repeat), timed(loop_batch, repeat)
    w = timed(whole, repeat)
    print(f"\ncost on a {duration:g} s log at 100 Hz, 3 controllers, {draws} draws "
          f"(median of {repeat}):")
    print(f"  per draw: replay() of the 3 controllers {a / draws * 1e3:.1f} ms, replay_batch() "
          f"per controller {b / draws * 1e3:.1f} ms (ratio batch/replay {b / a:.2f})")
    print(f"  predict() with {noise_draws} doubled-noise pairs and the self-replay: {w:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=15.0, help="coverage log length [s]")
    ap.add_argument("--draws", type=int, default=40)
    ap.add_argument("--noise-draws", type=int, default=8)
    ap.add_argument("--long", type=float, default=60.0, help="cost log length [s]")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    coverage(args.seeds, args.duration, args.draws, args.noise_draws)
    cost(args.long, args.draws, args.noise_draws, args.repeat)
    print(f"\n{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
