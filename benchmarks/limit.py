"""The co-simulation against the same physics solved directly (issue 18's limit), from one run.

    .venv/bin/python benchmarks/limit.py [SCENARIO] [--repeat N]

Times, in one process and as medians of N repeats: the hover co-simulation's stepping loop (the
FMUs loaded and Python started before the clock runs) and flapfsi.studies.direct (the same
kinematics, BET and Eq. 18: loads vectorised over every stage instant and strip, then the modal
equation stepped at the communication step, no FMI), split into its two parts; prints their
ratio and the agreement of the two solutions. Writes nothing; prints Markdown for docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from hover_speed import stepping_time  # noqa: E402

from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.harmonics import as_complex, harmonics  # noqa: E402
from flapfsi.orchestrator.master import Master  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402
from flapfsi.studies.direct import modal_loads, solve_direct  # noqa: E402
from flapfsi.studies.reference import one_way_model  # noqa: E402


def measure(scenario: str, library, repeat: int) -> dict:
    """Medians of ``repeat`` (taken in turn, so drift slows each alike): the co-simulation's
    stepping as recorded and recording q and dq only, the direct solution and its loads part."""
    sc = load_scenario(scenario, library)
    m = one_way_model(sc)
    # The same run recording only what the direct solution returns (q and dq of the structure):
    # formatting each results row costs about 0.5 us per value.
    text = Path(scenario).read_text().replace('"wings/', f'"{Path(scenario).parent / "wings"}/')
    head, _, _ = text.partition("[output]")
    cosim, cosim_lean, direct, loads = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        lean = Path(tmp) / "lean.toml"
        lean.write_text(head + '[output]\nrecord = ["structure.q", "structure.dq"]\nharmonics = ["structure.q"]\n')
        for _ in range(repeat):
            cosim.append(stepping_time(Path(scenario), library)[0])
            cosim_lean.append(stepping_time(lean, library)[0])
            t0 = time.perf_counter()
            sol = solve_direct(m, sc.start, sc.step, sc.n_steps)
            direct.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            modal_loads(m, sc.start + sc.step * np.arange(2 * sc.n_steps))
            loads.append(time.perf_counter() - t0)
    return {"scenario": sc, "model": m, "solution": sol, "cosim": statistics.median(cosim),
            "cosim_lean": statistics.median(cosim_lean), "direct": statistics.median(direct),
            "loads": statistics.median(loads)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(REPO / "scenarios" / "hover.toml"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    got = measure(args.scenario, library, args.repeat)
    sc, m, sol = got["scenario"], got["model"], got["solution"]
    c, d, lo, c_lean = got["cosim"], got["direct"], got["loads"], got["cosim_lean"]
    columns = len(sc.record)
    n = sc.n_steps
    print(f"{Path(args.scenario).name}: {n} steps; {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, numpy {np.__version__}; medians of {args.repeat}\n")
    print("| | s | us per step |\n|---|---:|---:|")
    print(f"| co-simulation stepping (3 FMUs, fmpy), recording {columns} variables as the scenario does | "
          f"{c:.4f} | {1e6 * c / n:.1f} |")
    print(f"| co-simulation stepping, recording structure.q and dq only (what the direct solution returns) | "
          f"{c_lean:.4f} | {1e6 * c_lean / n:.1f} |")
    print(f"| direct: BET loads at every stage instant, vectorised | {lo:.4f} | {1e6 * lo / n:.1f} |")
    print(f"| direct: Eq. 18 stepped (Gauss-Legendre RK, order 4) | {d - lo:.4f} | {1e6 * (d - lo) / n:.1f} |")
    print(f"| direct, total | {d:.4f} | {1e6 * d / n:.1f} |")
    print(f"\n**ratio co-simulation / direct: {c_lean / d:.1f}** with the same outputs, {c / d:.1f} recording "
          f"all {columns} variables (target of issue 18: 3)")
    with tempfile.TemporaryDirectory() as out:
        result = Master(sc).run(Path(out))
        inst = m.instances["structure"]
        worst = 0.0
        for k in range(m.wing.n_modes):
            ours = as_complex(harmonics(result.time, result.column(f"{inst}.q[{k + 1}]"), sc.period, (1, 3)))
            theirs = as_complex(harmonics(sol["time"], sol["q"][:, k], sc.period, (1, 3)))
            worst = max([worst] + [abs(ours[o] - theirs[o]) / abs(theirs[o]) for o in (1, 3)])
    print(f"co-simulation against direct, worst q_k harmonic: {worst:.2e} (both against the monolithic "
          f"solution: tests/test_direct.py, tests/test_accuracy_targets.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
