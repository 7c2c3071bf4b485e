"""Time the 19-case sensitivity study (scenarios/sensitivity.toml) on 1 and 2 local Dask workers.

    .venv/bin/python benchmarks/sweep_speed.py [--no-compare]

Each figure includes starting the local cluster and shipping the FMUs; the FMUs themselves are
built beforehand. Prints a Markdown table for docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.sweep import load_sweep, run_sweep  # noqa: E402
from flapfsi.sweeps import WingMetrics  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-compare", action="store_true", help="run the base model only")
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    times = {}
    for workers in (1, 2):
        sweep = load_sweep(REPO / "scenarios" / "sensitivity.toml")
        if args.no_compare:
            sweep.compare = None
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            counts = run_sweep(sweep, Path(out), library, workers=workers, case_metrics=WingMetrics({}))
            times[workers] = time.perf_counter() - t0
        assert counts["done"] == sweep.case_count, counts
    n = sweep.case_count
    models = "base only" if args.no_compare else "base and compared model"
    print(f"## Sensitivity sweep ({n} cases, {models}; {os.cpu_count()} cores)\n")
    print("| workers | wall time [s] | cases per second |")
    print("|---:|---:|---:|")
    for w, t in times.items():
        print(f"| {w} | {t:.1f} | {n / t:.2f} |")
    print(f"\nscaling 1 -> 2 workers: {times[1] / times[2]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
