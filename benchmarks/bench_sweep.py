"""Sweep speed, side by side in one run: a full `trackan.analysis.sweep.sweep` against the bare
batched
kernel it drives, on a 10-minute 100 Hz run.

    python benchmarks/bench_sweep.py [--points 10000] [--seconds 600] [--repeat 1]

* ``replay_batch``: the kernel call alone (all N gain sets, both sides, metrics only);
* ``sweep``: the whole sweep — Latin-hypercube sampling, validation of every gain set, the
  kernel, the predicted stability of every set and side, feasibility, Pareto front and best.

Prints wall times, controller steps per second (N sets × sides × samples / wall time) and the
sweep's overhead ratio over the kernel. The first kernel call (numba compile or cache load) is
excluded.
"""

from __future__ import annotations

import argparse

import numpy as np
from _timing import timed

from trackan.analysis.simulate import drive_bench_run
from trackan.analysis.sweep import Axis, Space, sweep
from trackan.engine import replay_batch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    run = drive_bench_run(args.seconds)
    space = Space("aitsm", (Axis("k1", 0.1, 5.0, "log"), Axis("k2", 0.3, 10.0, "log"),
                            Axis("lambda0", 0.5, 20.0, "log"), Axis("eta2", 1.0, 100.0, "log")),
                  {"variant": "corrected"})
    table = space.sample("lhs", args.points, 0)
    replay_batch(run, "aitsm", table.iloc[:64])  # compile / load the cache
    steps = args.points * 2 * len(run.data)
    t_kernel = timed(lambda: replay_batch(run, "aitsm", table), args.repeat)
    holder = {}

    def full() -> None:
        holder["res"] = sweep(run, "aitsm", space, method="lhs", n=args.points, seed=0,
                              include_defaults=False, progress=False)

    t_sweep = timed(full, args.repeat)
    res = holder["res"]
    best = res.metrics_of(res.best) if res.best is not None else {}
    print(f"run: {args.seconds:g} s at 100 Hz ({len(run.data)} samples per side), "
          f"{args.points} AITSM gain sets, both sides = {steps:.3g} controller steps")
    print(f"{'what':<16}{'wall [s]':>10}{'steps/s':>12}{'ratio':>8}")
    print(f"{'replay_batch':<16}{t_kernel:>10.2f}{steps / t_kernel:>12.3g}{1.0:>8.2f}")
    print(f"{'sweep':<16}{t_sweep:>10.2f}{steps / t_sweep:>12.3g}{t_sweep / t_kernel:>8.2f}")
    if best:
        print(f"best: row {res.best}, rmse left {best['left']['rmse']:.4g}, right "
              f"{best['right']['rmse']:.4g} rad/s; Pareto front {int(res.table['pareto'].sum())}"
              f" sets; {int(np.count_nonzero(res.table['feasible']))} feasible")


if __name__ == "__main__":
    main()
