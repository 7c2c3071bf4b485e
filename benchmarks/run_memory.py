"""Peak memory of a hover run against its length: results stream to disk, so it should not grow.

    .venv/bin/python benchmarks/run_memory.py [--wingbeats 10,100,1000,10000]

Each length runs twice in a fresh process each (`flapfsi run`, FMUs in a build folder of its own);
the figure is that process's peak resident set size (ru_maxrss of the child). The first run of a
scenario works out its Floquet stability check (SciPy loaded: about 40 MB), the second reads it
from the build folder's cache: both are printed, so that a length is never compared with another
across that difference. Prints a Markdown table for docs/benchmarks.md (10,000 wingbeats are
10^6 steps: about 10 minutes for the two runs).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def peak_rss_mb(wingbeats: int, build: Path) -> tuple[float, float, int]:
    text = (REPO / "scenarios" / "hover.toml").read_text()
    text = text.replace("wingbeats = 25", f"wingbeats = {wingbeats}").replace(
        "wings/", str(REPO / "scenarios" / "wings") + "/")
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Path(tmp) / "hover.toml"
        scenario.write_text(text)
        cmd = [sys.executable, "-c",
               "import resource, sys; from flapfsi.cli import main; code = main(sys.argv[1:]); "
               "print('RSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(code)",
               "--build-dir", str(build), "run", str(scenario), "--out", str(Path(tmp) / "run")]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=True)
        wall = time.perf_counter() - t0
        size = (Path(tmp) / "run" / "results.csv").stat().st_size
    kb = int(next(line.split()[1] for line in done.stdout.splitlines() if line.startswith("RSS")))
    return kb / 1024, wall, size


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--wingbeats", default="10,100,1000,10000", help="comma-separated run lengths")
    args = ap.parse_args()
    import shutil
    with tempfile.TemporaryDirectory() as tmp:
        build = Path(tmp) / "fmus"             # its own stability cache (build/stability beside it)
        shutil.copytree(REPO / "build" / "fmus", build, ignore=shutil.ignore_patterns("cache"))
        print("| wingbeats | steps | peak RSS, stability worked out [MB] | peak RSS, from its cache [MB] | "
              "results.csv [MB] | wall [s] |")
        print("|---:|---:|---:|---:|---:|---:|")
        for n in (int(v) for v in args.wingbeats.split(",")):
            cold, _, _ = peak_rss_mb(n, build)
            warm, wall, size = peak_rss_mb(n, build)
            print(f"| {n} | {100 * n} | {cold:.1f} | {warm:.1f} | {size / 2 ** 20:.1f} | {wall:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
