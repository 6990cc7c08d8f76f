"""Regenerate the bundled samples in data_samples/ (deterministic, byte for byte).

    python tools/make_samples.py [OUT_DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trackan.analysis.simulate import make_samples


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(__file__).resolve().parents[1] / "data_samples"
    ap.add_argument("out_dir", nargs="?", default=default, type=Path)
    args = ap.parse_args()
    for p in make_samples(args.out_dir):
        print(p)


if __name__ == "__main__":
    main()
