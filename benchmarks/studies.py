"""Studies that run many cases, timed (issue 18): the Floquet stability map at its documented
grid, the 19-case sensitivity sweep and a 1,000-case Latin-hypercube sweep on local Dask workers.

    .venv/bin/python benchmarks/studies.py [--workers 2] [--lhs-samples 1000] [--skip-lhs] [--skip-map] [--skip-sensitivity]

Sweep times include starting the local cluster and shipping the FMUs to it (the FMUs themselves
are built beforehand); cases per second per worker is cases / wall time / workers. The
Latin-hypercube sweep varies flap frequency, roll and pitch amplitudes and the pitch phase of
scenarios/hover.toml (25 wingbeats of 100 steps each, one-way BET): the sensitivity study's
parameters, as a space-filling design. Writes nothing in the repository; prints Markdown.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402
from flapfsi.orchestrator.sweep import load_sweep, run_sweep  # noqa: E402
from flapfsi.studies.report import map_stability  # noqa: E402
from flapfsi.sweeps import WingMetrics  # noqa: E402

LHS = """base = "{base}"

[sweep]
mode = "latin-hypercube"
samples = {samples}
seed = 1

[sweep.parameters]
"kinematics.f" = {{ min = 15.0, max = 35.0 }}
"kinematics.alpha0" = {{ min = "37.5 deg", max = "82.5 deg" }}
"kinematics.beta0" = {{ min = "22.5 deg", max = "67.5 deg" }}
"kinematics.phi_beta" = {{ min = "67.5 deg", max = "112.5 deg" }}
"""


def timed_sweep(path: Path, library, workers: int, compare: bool = True) -> tuple[float, int, float]:
    """Wall time, cases, and the cases' stepping time summed (every model of every case)."""
    sweep = load_sweep(path)
    if not compare:
        sweep.compare = None
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        counts = run_sweep(sweep, Path(out), library, workers=workers, case_metrics=WingMetrics({}))
        wall = time.perf_counter() - t0
        rows = [json.loads(p.read_text()) for p in (Path(out) / "cases").glob("*.json")]
    if counts["done"] != sweep.case_count:
        raise SystemExit(f"{path}: {counts}")
    stepping = sum(v for row in rows for k, v in row.items() if k.split(":")[-1] == "stepping_s")
    return wall, sweep.case_count, stepping


def overhead(wall: float, workers: int, stepping: float) -> float:
    """What a case costs a worker beyond its stepping, as a fraction of the stepping."""
    return wall * workers / stepping - 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--lhs-samples", type=int, default=1000)
    ap.add_argument("--skip-lhs", action="store_true")
    ap.add_argument("--skip-map", action="store_true", help="no stability map")
    ap.add_argument("--skip-sensitivity", action="store_true", help="no sensitivity sweep")
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    w = args.workers
    print(f"## Studies ({platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, numpy {np.__version__}; {w} local Dask workers)\n")
    print("| study | cases | wall [s] | cases per second per worker | stepping per case [s] | "
          "a case's cost beyond its stepping |")
    print("|---|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_map:
            sc = load_scenario(REPO / "scenarios" / "hover.toml", library)
            t0 = time.perf_counter()
            info = map_stability(sc, "kinematics.f=5:130:126", "kinematics.alpha0=0:180:61:deg",
                                 Path(tmp) / "map.png", steps=600)
            wall = time.perf_counter() - t0
            points = 126 * 61
            print(f"| stability map, 126 x 61 grid (one process; unstable: "
                  f"{', '.join(f'{100 * f:.1f} %' for f in info['unstable_fraction'])}) | {points} | {wall:.1f} | "
                  f"{points / wall:.0f} (one process) | | |")
        sensitivity = () if args.skip_sensitivity else (
            (True, "one-way and two-way BET per case, as shipped"), (False, "one-way BET only"))
        for compare, label in sensitivity:
            wall, n, stepping = timed_sweep(REPO / "scenarios" / "sensitivity.toml", library, w, compare)
            print(f"| sensitivity sweep (scenarios/sensitivity.toml; {label}) | {n} | {wall:.1f} | {n / wall / w:.2f} "
                  f"| {stepping / n:.3f} | {100 * overhead(wall, w, stepping):.0f} % |")
        if not args.skip_lhs:
            path = Path(tmp) / "lhs.toml"
            path.write_text(LHS.format(base=REPO / "scenarios" / "hover.toml", samples=args.lhs_samples))
            wall, n, stepping = timed_sweep(path, library, w)
            print(f"| Latin hypercube, 4 kinematic parameters (hover, one-way BET) | {n} | {wall:.1f} | "
                  f"{n / wall / w:.2f} | {stepping / n:.3f} | {100 * overhead(wall, w, stepping):.0f} % |")
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
