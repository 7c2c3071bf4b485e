"""Time ``flapfsi run SCENARIO`` as a user waits for it: the whole process, started from a shell.

    .venv/bin/python benchmarks/whole_process.py [SCENARIO] [--repeat N] [--flapfsi PATH]

Each repetition starts a new process (Python, the imports, loading the scenario and its FMUs, the
stability check, the run, writing the files) into a fresh folder; the run's own stepping time is
read from its summary.json. Prints each wall time, the median and its ratio to the median
stepping time. ``--flapfsi`` times another checkout's command (its own venv and build).
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def measure(command: Path, scenario: str, repeat: int) -> tuple[list[float], list[float]]:
    """Whole-process wall times and the runs' own stepping times, ``repeat`` runs after a warm one."""
    cwd = command.parents[2]                              # the checkout whose .venv/bin it is
    walls, stepping = [], []
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([str(command), "run", scenario, "--out", f"{tmp}/warm"], cwd=cwd, check=True,
                       capture_output=True)               # FMUs built, files in the page cache
        for k in range(repeat):
            out = Path(tmp) / f"run{k}"
            t0 = time.perf_counter()
            subprocess.run([str(command), "run", scenario, "--out", str(out)], cwd=cwd, check=True,
                           capture_output=True)
            walls.append(time.perf_counter() - t0)
            stepping.append(json.loads((out / "summary.json").read_text())["wall_time"]["stepping_s"])
    return walls, stepping


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="scenarios/hover.toml")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--flapfsi", default=str(REPO / ".venv" / "bin" / "flapfsi"),
                    help="the flapfsi command to time (default this checkout's)")
    args = ap.parse_args()
    command = Path(args.flapfsi)
    walls, stepping = measure(command, args.scenario, args.repeat)
    wall, step = statistics.median(walls), statistics.median(stepping)
    print(f"{platform.node()}, {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"{command}")
    print(f"flapfsi run {args.scenario}: whole process {', '.join(f'{w:.2f}' for w in walls)} s; "
          f"median {wall:.2f} s; stepping median {step:.2f} s; ratio {wall / step:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
