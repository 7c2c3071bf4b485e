"""Issue 29's five figures, measured here and printed against their targets.

    .venv/bin/python benchmarks/targets.py [--lhs-samples 1000] [--repeat 3] [--skip-lhs] [--skip-make-test]

1. ``flapfsi run scenarios/hover.toml`` as a whole process against its own stepping time (<= 2);
2. a sweep case's cost beyond its stepping (<= 15 %) and the 1,000-case Latin hypercube on 2
   workers (<= 180 s) (benchmarks/studies.py's sweep);
3. two-way implicit (hover_bilateral.toml) per step against one-way (hover.toml) (<= 5x): the two
   run in turn in one process, best of ``--repeat`` each, so the machine's drift slows both alike;
4. the co-simulation against the direct solution of the same equations, recording what the
   direct solution returns (<= 6; benchmarks/limit.py), with the same ratio for the FMUs' physics
   called per step without FMI (the bound a co-simulation step cannot beat);
5. ``make test`` on a fresh clone of this repository's HEAD (<= 4 min): a new virtual environment
   from the package registries, the FMU build, ruff, the layer check and the whole suite.

The "issue" column is what issue 29 measured on its day. Prints Markdown; writes nothing in the
repository (the clone and the sweep live in temporary folders).
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

import limit  # noqa: E402
import studies  # noqa: E402
import whole_process  # noqa: E402
from hover_speed import stepping_time  # noqa: E402

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.master import Master  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402

SCENARIOS = REPO / "scenarios"


def two_way_ratio(library, repeat: int) -> tuple[float, float, float]:
    """(two-way implicit / one-way per step, best of ``repeat`` each in turn; sweeps a step; one-way s)."""
    one, two = [], []
    for _ in range(repeat):
        one.append(stepping_time(SCENARIOS / "hover.toml", library)[0])
        two.append(stepping_time(SCENARIOS / "hover_bilateral.toml", library)[0])
    sc = load_scenario(SCENARIOS / "hover_bilateral.toml", library)
    with tempfile.TemporaryDirectory() as out:
        sweeps = Master(sc).run(Path(out)).summary["implicit"]["iterations"]["mean"]
    return min(two) / min(one), sweeps, min(one)


def make_test_minutes() -> tuple[float, float, str, int]:
    """Minutes of ``make test`` on a fresh clone of HEAD, the CPU minutes of it and its children
    (the machine's speed drifts by half from one hour to the next; the CPU time shows it), pytest's
    last line and the exit status."""
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / "flapfsi"
        subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(["make", "test"], cwd=clone, capture_output=True, text=True,
                              env={**os.environ, "CI": "true"})
        minutes = (time.perf_counter() - t0) / 60
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / 60
    ends = [line.strip("= ") for line in done.stdout.splitlines() if " passed" in line and " in " in line]
    if done.returncode:
        print(done.stdout[-3000:], done.stderr[-3000:], sep="\n", file=sys.stderr)
    return minutes, cpu, ends[-1] if ends else "", done.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lhs-samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-lhs", action="store_true", help="no Latin-hypercube sweep (figure 2)")
    ap.add_argument("--skip-make-test", action="store_true", help="no make test on a fresh clone (figure 5)")
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    rows = []

    walls, stepping = whole_process.measure(REPO / ".venv" / "bin" / "flapfsi", "scenarios/hover.toml", 5)
    whole = statistics.median(walls) / statistics.median(stepping)
    rows.append(("`flapfsi run scenarios/hover.toml`, whole process / its stepping (median of 5)",
                 "5.2 (2.15 s / 0.41 s)", f"{whole:.2f} ({statistics.median(walls):.2f} s / "
                 f"{statistics.median(stepping):.2f} s)", "<= 2", whole <= 2))

    if not args.skip_lhs:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "lhs.toml"
            path.write_text(studies.LHS.format(base=SCENARIOS / "hover.toml", samples=args.lhs_samples))
            wall, n, case_stepping = studies.timed_sweep(path, library, args.workers)
        beyond = studies.overhead(wall, args.workers, case_stepping)
        rows.append((f"sweep: a case's cost beyond its stepping ({n}-case Latin hypercube, {args.workers} workers)",
                     "80 %", f"{100 * beyond:.0f} % ({case_stepping / n:.2f} s of stepping a case)", "<= 15 %",
                     beyond <= 0.15))
        scaled = wall * 1000 / n
        rows.append((f"sweep: 1,000-case Latin hypercube on {args.workers} workers" +
                     ("" if n == 1000 else f" (scaled from {n} cases)"), "359 s", f"{scaled:.1f} s", "<= 180 s",
                     scaled <= 180))

    ratio, sweeps, one = two_way_ratio(library, args.repeat)
    rows.append(("two-way implicit (IQN-ILS) per step / one-way", "11.2x (4.84 sweeps a step)",
                 f"{ratio:.2f}x ({sweeps:.2f} sweeps a step; one-way {1e6 * one / 2500:.0f} us a step)", "<= 5x",
                 ratio <= 5))

    got = limit.measure(str(SCENARIOS / "hover.toml"), library, args.repeat)
    direct = got["cosim_lean"] / got["direct"]
    rows.append(("co-simulation / direct solution, the same outputs (benchmarks/limit.py)", "8.1-8.3",
                 f"{direct:.2f} ({1e6 * got['cosim_lean'] / 2500:.0f} / {1e6 * got['direct'] / 2500:.1f} us a step; "
                 f"the FMUs' physics alone, without FMI: {got['physics'] / got['direct']:.1f})",
                 "<= 6", direct <= 6))

    if not args.skip_make_test:
        minutes, cpu, tests, rc = make_test_minutes()
        whole_min, sec = divmod(round(60 * minutes), 60)     # never "3 min 60 s"
        rows.append(("`make test` on a fresh clone", "6 min 55 s (334 tests)",
                     f"{whole_min} min {sec} s ({cpu:.1f} CPU-min; {tests})" +
                     ("" if rc == 0 else f" (FAILED, exit {rc})"), "<= 4 min", minutes <= 4 and rc == 0))

    print(f"## Issue 29's figures ({platform.node()}: {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}; "
          f"{time.strftime('%Y-%m-%d %H:%M')})\n")
    print("| figure | issue 29 | now | target | met |\n|---|---|---|---|---|")
    for what, then, now, target, met in rows:
        print(f"| {what} | {then} | {now} | {target} | {'yes' if met else 'no'} |")
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
