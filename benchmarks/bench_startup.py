"""Start-up, side by side in one run: how long a fresh process takes, and its peak memory.

    python benchmarks/bench_startup.py [--repeat 10]

Each command runs as a fresh process, the commands in turn (A B C … A B C …), ``--repeat``
times; printed are the median wall time, the median peak RSS (``ru_maxrss`` of each finished
child from ``os.wait4``), and the ratio of medians to the reference ``python -c "import numpy,
pandas"`` — what any pandas tool pays before it does anything.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _one(cmd: list[str]) -> tuple[float, float]:
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} exited with {proc.returncode}")
    return wall, usage.ru_maxrss / 1024.0  # kB → MB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    # the console script of this interpreter's environment
    script = Path(sys.executable).with_name("trackan")
    exe = str(script) if script.is_file() else f"{sys.executable} -m trackan"
    cmds = {
        'python -c "import numpy, pandas"': [sys.executable, "-c", "import numpy, pandas"],
        "trackan --version": [*exe.split(), "--version"],
        "trackan --help": [*exe.split(), "--help"],
        "trackan replay --help": [*exe.split(), "replay", "--help"],
        'python -c "import trackan"': [sys.executable, "-c", "import trackan"],
        'python -c "import trackan; trackan.FieldRun"': [
            sys.executable, "-c", "import trackan; trackan.FieldRun"],
    }
    for c in cmds.values():  # warm the file cache
        _one(c)
    walls: dict[str, list[float]] = {k: [] for k in cmds}
    rss: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(args.repeat):
        for k, c in cmds.items():
            w, m = _one(c)
            walls[k].append(w)
            rss[k].append(m)
    ref = 'python -c "import numpy, pandas"'
    w_ref = statistics.median(walls[ref])
    print(f"process start, medians of {args.repeat} (commands in turn); ratio = wall / wall of "
          f"{ref}")
    print(f"  {'command':<46} {'wall s':>8} {'peak MB':>9} {'ratio':>7}")
    for k in cmds:
        w = statistics.median(walls[k])
        print(f"  {k:<46} {w:8.3f} {statistics.median(rss[k]):9.1f} {w / w_ref:7.2f}")


if __name__ == "__main__":
    main()
