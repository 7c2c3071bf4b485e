"""A Dask worker's memory over many sweep cases: its RSS after a warm-up and after N cases.

    .venv/bin/python benchmarks/sweep_memory.py [--cases 10000] [--workers 2]

Each case is what a sweep's worker runs (orchestrator.sweep.run_case): the hover scenario's files
written to a case folder, its FMUs instantiated, one wingbeat of 25 steps, the summary read. A
worker that leaks grows with the cases (0.85 MB a case before issue 25: its FMUs were extracted
anew every case, and a shared library once loaded stays mapped). Prints a Markdown table for
docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.sweep import _quiet_cluster, package_scenario, run_case  # noqa: E402

WARM_UP = 50


def rss_mb() -> float:
    import psutil
    return psutil.Process().memory_info().rss / 2 ** 20


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from distributed import Client, as_completed
    with tempfile.TemporaryDirectory(prefix="flapfsi_sweep_memory_") as tmp:
        base = Path(tmp) / "base.toml"
        text = (REPO / "scenarios" / "hover.toml").read_text().replace("wings/", str(REPO / "scenarios" / "wings") + "/")
        base.write_text(text.replace("wingbeats = 25", "wingbeats = 1").replace("steps_per_wingbeat = 100",
                                                                               "steps_per_wingbeat = 25")
                        .replace("orders = [1, 3]", "orders = [1]"))
        package = package_scenario(base, {}, FlapFsiLibrary(REPO / "build" / "fmus"), base)
        cluster = _quiet_cluster(args.workers, Path(tmp) / ".work")
        client = Client(cluster)
        try:
            shared = client.scatter(package, broadcast=True)

            def run(n, prefix):
                futures = as_completed()
                for i in range(n):
                    # keys like a sweep's case ids: Dask keeps metrics per key prefix (the part
                    # before the numbers), and "c17" would be a prefix of its own
                    futures.add(client.submit(run_case, shared, f"{prefix}{i}", key=f"case-{i:06d}-{prefix}", pure=False))
                for f in futures:
                    f.result()
            run(WARM_UP * args.workers, "w")
            before = client.run(rss_mb)
            t0 = time.perf_counter()
            run(args.cases, "c")
            seconds = time.perf_counter() - t0
            after = client.run(rss_mb)
        finally:
            client.close()
            cluster.close()
    print(f"## A sweep worker's memory over {args.cases:,} cases\n")
    print(f"- machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"{args.workers} local workers, after {WARM_UP} warm-up cases each")
    print(f"- {args.cases:,} cases in {seconds:.0f} s ({args.cases / seconds:.1f} cases/s)\n")
    print("| worker | RSS before [MB] | RSS after [MB] | growth per case [kB] |")
    print("|---|---:|---:|---:|")
    per_worker = args.cases / len(before)
    for w in before:
        print(f"| {w.rsplit(':', 1)[-1]} | {before[w]:.1f} | {after[w]:.1f} | "
              f"{1024 * (after[w] - before[w]) / per_worker:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
