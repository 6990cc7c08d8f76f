"""Do the default 95 % intervals of `trackan.identify_drive` cover the truth under model error?

Per sample and seed a closed-loop drive-bench run (`trackan.analysis.simulate.drive_bench_run`, the
simulator behind ``data_samples/bench_mixed_aitsm.parquet``) is fitted with the defaults
(load model ``coulomb``, Newey–West HAC intervals), while the load that really acts is a shape
the model does not have:

* ``bench``: the bench profile (`reference_profile`, started at a random phase), the bench
  plant (m 0.050 / 0.047, n 0.95 / 1.00) and a slowly varying load ``0.3 + Σ a_i·sin(2π t/T_i
  + φ_i)`` (three terms, T in 3–15 s, ±`AMP` V in all, random per seed), as a bench brake that
  wanders would give;
* ``field``: a field-like profile (`wave_reference`: ramps, speed waves, turns and a stop,
  from a random point), the nominal plant (0.043, 1.025) and a terrain-like load that changes
  with the distance the track has travelled (patches 1–4 m long);
* ``slip``: ``field`` plus a speed-dependent, slip-like ``0.05·tanh(ω/0.5)`` V. Printed to
  show the limit, not asserted: a load that depends on the speed is, to first order, part of
  n (n_eff = n + ∂d/∂ω), so no interval of the drive's own n should be expected to cover it —
  the load-model hint and the residual are what point to it.

Printed per sample: the share of intervals of m and of n that hold the truth (both sides of
every seed count), the median relative half-width, the median |error|/se, and the share of
fits with verdict ``ok``; the old Jacobian intervals (``interval="jacobian"``) side by side.
Then the bundled field samples fitted with the defaults against the effective drive
m_eff = m + G·M·r_s/2 and nominal n (a reference only: on a driving log neither is an exact
truth — the terrain load depends on the speed and so mixes into n).

    python benchmarks/bench_coverage.py [--seeds 40] [--duration 20]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import trackan as ta
from trackan.analysis.simulate import (
    BENCH_PLANT,
    drive_bench_run,
    reference_profile,
    wave_reference,
)
from trackan.identify import identify_drive
from trackan.model.drive import DriveParams

SIDES = ("left", "right")
SAMPLES = ("bench", "field", "slip")
AMP = 0.1  # V: amplitude of the unmodelled part of the load
DT = 0.01
NOMINAL = DriveParams(0.043, 1.025)


def scenario(sample: str, seed: int, duration: float = 20.0
             ) -> tuple[ta.FieldRun, dict[str, DriveParams]]:
    """One simulated run of ``sample`` with model error, and its true plant per side."""
    rng = np.random.default_rng(10_000 * (SAMPLES.index(sample) + 1) + seed)
    n = round(duration / DT)
    t = np.arange(n) * DT
    if sample == "bench":
        start = rng.uniform(0.0, 60.0)
        ref = {s: reference_profile(t + start, s) for s in SIDES}
        plant = dict(BENCH_PLANT)
        load = {}
        for s in SIDES:
            w = rng.dirichlet(np.ones(3)) * AMP
            per = rng.uniform(3.0, 15.0, 3)
            ph = rng.uniform(0.0, 2 * np.pi, 3)
            load[s] = 0.3 + (w[:, None] * np.sin(2 * np.pi * t / per[:, None]
                                                 + ph[:, None])).sum(axis=0)
    elif sample in ("field", "slip"):
        k0 = int(rng.integers(0, round(20.0 / DT)))
        long = wave_reference(duration + 20.0, DT)
        ref = {s: long[s][k0:k0 + n] for s in SIDES}
        plant = {s: NOMINAL for s in SIDES}
        load = {}
        for s in SIDES:
            dist = np.cumsum(ref[s]) * DT * 0.12  # m travelled by the track (r_s 0.12 m)
            w = rng.dirichlet(np.ones(3)) * AMP
            lam = rng.uniform(1.0, 4.0, 3)
            ph = rng.uniform(0.0, 2 * np.pi, 3)
            patches = (w[:, None] * np.sin(2 * np.pi * dist / lam[:, None]
                                           + ph[:, None])).sum(axis=0)
            load[s] = 0.2 + patches
            if sample == "slip":
                load[s] = load[s] + 0.05 * np.tanh(ref[s] / 0.5)
    else:
        raise ValueError(f"sample must be one of {SAMPLES}, got {sample!r}")
    run = drive_bench_run(duration, DT, plant=plant, load=load, reference=ref, seed=seed)
    return run, plant


@dataclass(frozen=True)
class Coverage:
    """Coverage figures of one sample over its seeds (both sides of each seed count)."""

    sample: str
    interval: str
    fits: int
    cover_m: float
    cover_n: float
    half_m: float  # median relative half-width of the m interval
    half_n: float
    z_m: float  # median |error| / se
    z_n: float
    ok: float  # share of verdict "ok"

    def row(self) -> str:
        return (f"{self.sample:<6} {self.interval:<9} {self.fits:>4}  {self.cover_m:>6.0%} "
                f"{self.cover_n:>6.0%}  {self.half_m:>7.1%} {self.half_n:>7.2%}  "
                f"{self.z_m:>5.2f} {self.z_n:>5.2f}  {self.ok:>5.0%}")


HEADER = ("sample interval  fits  cov m  cov n  half m  half n   |z|m  |z|n    ok\n"
          "------ --------- ----  -----  -----  ------  ------  ----- -----  ----")


def coverage(sample: str, seeds: Sequence[int], duration: float = 20.0, **fit_kw: object
             ) -> Coverage:
    """Fit every seed's run with ``identify_drive(run, **fit_kw)`` and count."""
    hits = {"m": 0, "n": 0}
    half: dict[str, list[float]] = {"m": [], "n": []}
    z: dict[str, list[float]] = {"m": [], "n": []}
    ok = total = 0
    for seed in seeds:
        run, truth = scenario(sample, seed, duration)
        fit = identify_drive(run, **fit_kw)  # type: ignore[arg-type]
        for s in SIDES:
            f = fit[s]
            total += 1
            ok += f.verdict == "ok"
            for nm, true in (("m", truth[s].m), ("n", truth[s].n)):
                lo, hi = f.ci[nm]
                est = f.estimate[nm]
                hits[nm] += lo <= true <= hi
                half[nm].append((hi - lo) / 2 / abs(est))
                z[nm].append(abs(est - true) / f.se[nm] if f.se[nm] > 0 else np.inf)
    return Coverage(sample, str(fit_kw.get("interval", "hac")), total, hits["m"] / total,
                    hits["n"] / total, float(np.median(half["m"])), float(np.median(half["n"])),
                    float(np.median(z["m"])), float(np.median(z["n"])), ok / total)


def field_samples() -> list[str]:
    """The bundled field samples against m_eff and nominal n (a reference, not a truth)."""
    from trackan.model.vehicle import VehicleParams

    vp = VehicleParams()
    m_eff = NOMINAL.m + vp.load_gain * vp.mass * vp.sprocket_radius / 2
    root = Path(__file__).resolve().parents[1] / "data_samples"
    lines = [f"bundled field samples vs m_eff {m_eff:.4g}, n {NOMINAL.n:g} (default fit):"]
    for p in sorted(root.glob("field_*_aitsm.parquet")):
        fit = identify_drive(ta.FieldRun.read_parquet(p))
        for s in SIDES:
            f = fit[s]
            cm = f.ci["m"][0] <= m_eff <= f.ci["m"][1]
            cn = f.ci["n"][0] <= NOMINAL.n <= f.ci["n"][1]
            lines.append(f"  {p.stem:<26} {s:<5} {f.verdict:<11} m {f.estimate['m']:.4g} "
                         f"[{f.ci['m'][0]:.4g}, {f.ci['m'][1]:.4g}] {'∋' if cm else '∌'} m_eff"
                         f"   n {f.estimate['n']:.4g} [{f.ci['n'][0]:.4g}, {f.ci['n'][1]:.4g}]"
                         f" {'∋' if cn else '∌'} n")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--duration", type=float, default=20.0, help="run length [s]")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"{args.seeds} seeds × 2 sides, {args.duration:g} s runs, load ±{AMP:g} V not in the "
          "model; nominal 95 %")
    print(HEADER)
    for sample in SAMPLES:
        for interval in ("hac", "jacobian"):
            print(coverage(sample, range(args.seeds), args.duration, interval=interval).row())
    print()
    for line in field_samples():
        print(line)
    print(f"\n{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
