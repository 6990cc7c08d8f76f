"""The analysis as a user runs it: the CLI end to end, by log length, cold and warm.

    python benchmarks/bench_pipeline.py [--minutes 1,5,10] [--commands] [--cold]

For each length, a field run of that many minutes with the body's signals (``trackan
simulate``, 100 Hz, L path, sandy loam) is analysed by ``trackan replay LOG --json -q`` in a
fresh interpreter (identification, the coupled plant, three controllers, intervals), warm
(numba's cache filled by a first run that is not counted). Printed per length: wall time,
real-time factor (the run's duration over the wall time), peak memory of the process, and the
time of each stage the command says (`trackan._progress`, read from its stage lines).

``--cold``: the README's main command (``trackan replay data_samples/bench_mixed_aitsm.parquet``)
and the shortest length once more with an empty kernel cache (what a fresh install meets),
side by side with the warm figures, and when the first stage line appeared.

``--commands``: ``compare`` of three runs of the shortest length, ``report`` of one, and
``batch`` of the three (``--workers 2``) against three single analyses divided by the cores.

Every figure is one run on a machine that may be busy: read the ratios, not the seconds. The
logs and caches live in a temporary folder that is removed at the end.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
README_LOG = ROOT / "data_samples" / "bench_mixed_aitsm.parquet"
_STAGE = re.compile(r"^trackan: \[ *([0-9.]+) s\] (.+)…$")

# runs trackan's CLI in this interpreter with every stage said at once, then its peak memory
_WRAP = """
import resource, sys, time
t0 = time.monotonic()
from trackan._progress import reporting
from trackan.cli import main
sys.argv = ["trackan", *sys.argv[1:]]
code = 0
with reporting(stream=sys.stderr, after=0):
    try:
        main()
    except SystemExit as e:
        code = e.code or 0
sys.stderr.write(f"bench: wall {time.monotonic() - t0:.3f} s, peak "
                 f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss} kB, exit {code}\\n")
sys.exit(code)
"""


def _cli(args: list[str], env: dict[str, str]) -> dict[str, Any]:
    """One CLI command in a fresh interpreter: wall time (from the process start), the time
    of the first stage line, each stage's duration, peak memory, exit code."""
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", _WRAP, *args], capture_output=True, text=True,
                       env=env, check=False, cwd=ROOT)
    wall = time.monotonic() - t0
    stages: list[tuple[float, str]] = []
    peak = 0.0
    for ln in r.stderr.splitlines():
        m = _STAGE.match(ln)
        if m:
            stages.append((float(m.group(1)), m.group(2)))
        m2 = re.match(r"bench: wall ([0-9.]+) s, peak ([0-9]+) kB", ln)
        if m2:
            peak = int(m2.group(2)) / 1024
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    inner = [t for t, _ in stages]
    ends = [*inner[1:], wall] if inner else []
    durations: dict[str, float] = {}
    for (t, name), end in zip(stages, ends, strict=True):
        key = re.sub(r"[0-9]+ plant draws", "N plant draws", name.split(" (")[0])
        durations[key] = durations.get(key, 0.0) + end - t
    return {"wall": wall, "first": inner[0] if inner else None, "stages": durations,
            "peak_mb": peak}


def _simulate(out: Path, minutes: float, seed: int, soil: str, env: dict[str, str]) -> Path:
    subprocess.run([sys.executable, "-m", "trackan", "simulate", "--duration",
                    str(60 * minutes), "--seed", str(seed), "--soil", soil, "-o", str(out)],
                   check=True, capture_output=True, env=env, cwd=ROOT)
    return out


def _show(label: str, duration: float | None, r: dict[str, Any]) -> None:
    rt = f"{duration / r['wall']:6.1f}× real time" if duration else " " * 17
    first = f", first line at {r['first']:.1f} s" if r["first"] is not None else ""
    print(f"  {label:<34} {r['wall']:7.1f} s  {rt}  peak {r['peak_mb']:6.0f} MB{first}")
    for k, v in sorted(r["stages"].items(), key=lambda kv: -kv[1]):
        if v >= 0.05 * r["wall"]:
            print(f"      {v:6.1f} s  {k}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", default="1,5,10", help="log lengths [min], comma-separated")
    ap.add_argument("--cold", action="store_true", help="also with an empty kernel cache")
    ap.add_argument("--commands", action="store_true", help="also compare, report, batch")
    a = ap.parse_args()
    lengths = [float(x) for x in a.minutes.split(",") if x.strip()]
    with tempfile.TemporaryDirectory(prefix="trackan-bench-") as tmp:
        base = Path(tmp)
        warm_cache = base / "cache-warm"
        env = {**os.environ, "NUMBA_CACHE_DIR": str(warm_cache),
               "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
        print(f"trackan bench_pipeline: {os.cpu_count()} cores, load average "
              f"{os.getloadavg()[0]:.2f}; `trackan replay LOG --json -q`, one run each")
        logs = {m: _simulate(base / f"run_{m:g}min.parquet", m, 0, "sandy-loam", env)
                for m in lengths}
        _cli(["replay", str(logs[lengths[0]]), "--json", "-q"], env)  # fills the cache
        print("warm (kernels cached):")
        walls = {}
        for m in lengths:
            r = _cli(["replay", str(logs[m]), "--json", "-q"], env)
            walls[m] = r["wall"]
            _show(f"{m:g}-minute log", 60 * m, r)
        if len(lengths) > 1:
            m0 = lengths[0]
            for m in lengths[1:]:
                print(f"  growth {m0:g} → {m:g} min: time ×{walls[m] / walls[m0]:.2f} for "
                      f"length ×{m / m0:.2f}")
        if a.cold:
            _cli(["replay", str(README_LOG), "--json", "-q"], env)  # its kernels, warm too
            print("cold (empty kernel cache, as after a fresh install):")
            for label, log, dur in (("README main command", README_LOG, None),
                                    (f"{lengths[0]:g}-minute log", logs[lengths[0]],
                                     60 * lengths[0])):
                cold = {**env, "NUMBA_CACHE_DIR": str(base / f"cache-cold-{len(label)}")}
                _show(label + ", cold", dur, _cli(["replay", str(log), "--json", "-q"], cold))
                _show(label + ", warm", dur, _cli(["replay", str(log), "--json", "-q"], env))
        if a.commands:
            m = lengths[0]
            three = [logs[m], _simulate(base / "b.parquet", m, 1, "dry-sand", env),
                     _simulate(base / "c.parquet", m, 2, "sandy-loam", env)]
            print(f"commands on {m:g}-minute logs (warm):")
            singles = [_cli(["replay", str(p), "--json", "-q"], env)["wall"] for p in three]
            _show("compare of 3 runs", None,
                  _cli(["compare", *map(str, three), "--json", "-q"], env))
            _show("report of 1 run", None,
                  _cli(["report", str(three[0]), "-o", str(base / "r.html"), "-q"], env))
            b = _cli(["batch", *map(str, three), "-o", str(base / "out"), "--workers", "2",
                      "--json", "-q"], env)
            _show("batch of 3 runs (2 workers)", None, b)
            ideal = sum(singles) / min(2, os.cpu_count() or 1)
            print(f"      three single analyses {sum(singles):.1f} s; over 2 cores "
                  f"{ideal:.1f} s; batch / that = {b['wall'] / ideal:.2f}")


if __name__ == "__main__":
    main()
