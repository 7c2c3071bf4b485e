"""Time the hover co-simulation: the whole stepping loop, and each FMU and the master apart.

    .venv/bin/python benchmarks/hover_speed.py [SCENARIO] [--repeat N]

FMUs are loaded and Python is started before the clock runs. Per-FMU figures come from a second,
instrumented run that wraps every FMI call with a timer (that wrapper's own cost is measured and
subtracted). Writes nothing; prints a Markdown table for docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator import fmi  # noqa: E402
from flapfsi.orchestrator.master import Master  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402


def stepping_time(scenario_path: Path, library) -> tuple[float, int]:
    sc = load_scenario(scenario_path, library)
    with tempfile.TemporaryDirectory() as out:
        result = Master(sc).run(Path(out))
    return result.summary["wall_time"]["stepping_s"], sc.n_steps


def instrumented(scenario_path: Path, library) -> tuple[dict, int, float]:
    """Seconds spent in each instance's doStep, getReal and setReal, and the timer overhead."""
    spent = defaultdict(float)
    originals = fmi.FmuInstance.do_step, fmi.RealPort.read, fmi.RealPort.write
    clock = time.perf_counter

    def do_step(self, t, h):
        t0 = clock()
        originals[0](self, t, h)
        spent[(self.name, "doStep")] += clock() - t0

    def read(self):
        t0 = clock()
        originals[1](self)
        spent[(self.instance.name, "getReal")] += clock() - t0

    def write(self):
        t0 = clock()
        originals[2](self)
        spent[(self.instance.name, "setReal")] += clock() - t0

    t0 = clock()
    for _ in range(100000):
        t1 = clock()
        spent[("_", "_")] += clock() - t1
    overhead = (clock() - t0) / 100000
    spent.clear()
    fmi.FmuInstance.do_step, fmi.RealPort.read, fmi.RealPort.write = do_step, read, write
    try:
        total, n = stepping_time(scenario_path, library)
    finally:
        fmi.FmuInstance.do_step, fmi.RealPort.read, fmi.RealPort.write = originals
    return spent, n, total, overhead


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default=str(REPO / "scenarios" / "hover.toml"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    runs = []
    for _ in range(args.repeat):
        t, n = stepping_time(Path(args.scenario), library)
        runs.append(t)
    spent, n, total_instr, overhead = instrumented(Path(args.scenario), library)
    best, median = min(runs), statistics.median(runs)
    print(f"## Hover co-simulation speed ({Path(args.scenario).name})\n")
    print(f"- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"- {n} communication steps, FMUs loaded and Python started before timing, "
          f"{args.repeat} runs")
    print(f"- stepping loop: best {best:.3f} s, median {median:.3f} s "
          f"({1e6 * best / n:.0f} us per step)\n")
    print("| part | per step [us] | share |")
    print("|---|---:|---:|")
    accounted = 0.0
    calls_per_kind = defaultdict(float)
    for (inst, kind), secs in sorted(spent.items()):
        calls = n if kind == "doStep" else n  # one call of each kind per instance and step
        us = 1e6 * (secs - calls * overhead) / n
        calls_per_kind[inst] += us
        accounted += us
        print(f"| {inst} {kind} | {us:.1f} | {us / (1e6 * total_instr / n):.0%} |")
    master = 1e6 * total_instr / n - accounted - 1e6 * overhead * len(spent)
    print(f"| master (gather, record, loop) | {master:.1f} | {master / (1e6 * total_instr / n):.0%} |")
    for inst, us in calls_per_kind.items():
        print(f"| **{inst} total** | {us:.1f} | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
