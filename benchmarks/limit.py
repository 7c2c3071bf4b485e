"""The co-simulation against the same physics solved directly (issue 18's limit), from one run.

    .venv/bin/python benchmarks/limit.py [SCENARIO] [--repeat N]

Times, in one process and as medians of N repeats: the hover co-simulation's stepping loop (the
FMUs loaded and Python started before the clock runs), the FMUs' physics alone (the functions of
flapfsi.fmus the slaves call each step, called the same way, without FMI or master: what is
left of a step when FMI costs nothing) and flapfsi.studies.direct (the same kinematics, BET and
Eq. 18: loads vectorised over every stage instant and strip, then the modal equation stepped at
the communication step, no FMI), split into its two parts; prints their ratios and the agreement
of the solutions. Writes nothing; prints Markdown for docs/benchmarks.md.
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

from flapfsi.fmus.bet import modal_forces, step_mean_forces, strip_loads  # noqa: E402
from flapfsi.fmus.modal import ModalIntegrator, ModalParameters  # noqa: E402
from flapfsi.fmus.sampled import SampleHistory  # noqa: E402
from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.harmonics import as_complex, harmonics  # noqa: E402
from flapfsi.orchestrator.master import Master  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario, parameter_values  # noqa: E402
from flapfsi.studies.direct import modal_loads, solve_direct  # noqa: E402
from flapfsi.studies.reference import one_way_model  # noqa: E402


def physics_per_step(sc, m) -> tuple[float, np.ndarray]:
    """Seconds of the FMUs' physics over the run, called as the slaves of a Gauss-Seidel hover
    call it each step (kinematics at the step's end; the BET's step mean from its input samples;
    Eq. 18's integrator with Q the step mean), and q at the end (the co-simulation's, if the
    replay is faithful)."""
    aero, structure = (parameter_values(sc, m.roles[r]) for r in ("aero", "structure"))
    if not (aero.get("inputs_at_step_end") and structure.get("inputs_at_step_end") and structure.get("Q_step_mean")):
        raise ValueError(f"{sc.file}: the replay follows hover.toml's Gauss-Seidel wiring (inputs at the step's end, "
                         "the structure's Q the BET's step mean)")
    n, t0, h = m.wing.n_modes, sc.start, sc.step
    el, coef = m.aero.elements, m.aero.coef
    params = ModalParameters.from_wing(m.wing, f_n=m.f_n, zeta=m.zeta)
    integrator = ModalIntegrator(params, m.q0, m.dq0, input_order=int(structure.get("input_order", 2)),
                                 substeps=int(structure.get("substeps", 1)), inputs_at_step_end=True, Q_step_mean=True)
    history = SampleHistory(2, 9 + 3 * n)
    row = np.zeros(9 + 3 * n)                       # the BET's inputs: Omega, dOmega, V_inf, q, dq, ddq
    _, Omega, dOmega = m.kinematics.state(t0)
    row[0:3], row[3:6] = Omega, dOmega             # tuples from the kinematics
    history.add(t0, row)
    Q0, _ = modal_forces(el, strip_loads(el, coef, row[0:3], row[3:6], None, row[6:9]))
    integrator.start(t0, np.r_[row[:6], Q0])
    started = time.perf_counter()
    for k in range(sc.n_steps):
        t = t0 + k * h
        _, Omega, dOmega = m.kinematics.state(t + h)
        row[0:3], row[3:6] = Omega, dOmega
        history.add(t + h, row)
        with np.errstate(all="ignore"):
            Q_mean, _, _, _, _ = step_mean_forces(el, coef, lambda f, t=t: history.at(t, h, f), False, now=1.0,
                                                  instant=True)
        integrator.step(t, h, np.r_[row[:6], Q_mean])
    return time.perf_counter() - started, integrator.q.copy()


def lean_scenario(scenario: Path, folder: Path) -> Path:
    """The same run recording only what the direct solution returns (q and dq of the structure):
    formatting each results row costs about 0.5 us per value."""
    text = scenario.read_text().replace('"wings/', f'"{scenario.resolve().parent / "wings"}/')
    head, _, _ = text.partition("[output]")
    path = folder / "lean.toml"
    path.write_text(head + '[output]\nrecord = ["structure.q", "structure.dq"]\nharmonics = ["structure.q"]\n')
    return path


def measure(scenario: str, library, repeat: int) -> dict:
    """Medians of ``repeat`` (taken in turn, so drift slows each alike): the co-simulation's
    stepping as recorded and recording q and dq only, the FMUs' physics alone, the direct solution
    and its loads part."""
    sc = load_scenario(scenario, library)
    m = one_way_model(sc)
    cosim, cosim_lean, physics, direct, loads = [], [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        lean = lean_scenario(Path(scenario), Path(tmp))
        for _ in range(repeat):
            cosim.append(stepping_time(Path(scenario), library)[0])
            cosim_lean.append(stepping_time(lean, library)[0])
            seconds, q_end = physics_per_step(sc, m)
            physics.append(seconds)
            t0 = time.perf_counter()
            sol = solve_direct(m, sc.start, sc.step, sc.n_steps)
            direct.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            modal_loads(m, sc.start + sc.step * np.arange(2 * sc.n_steps))
            loads.append(time.perf_counter() - t0)
    return {"scenario": sc, "model": m, "solution": sol, "cosim": statistics.median(cosim),
            "cosim_lean": statistics.median(cosim_lean), "physics": statistics.median(physics), "q_end": q_end,
            "direct": statistics.median(direct),
            "loads": statistics.median(loads)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(REPO / "scenarios" / "hover.toml"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    try:
        got = measure(args.scenario, library, args.repeat)
    except ValueError as exc:          # not the one-way hover wiring the direct solution and the replay solve
        print(f"limit.py: {exc}", file=sys.stderr)
        return 2
    sc, m, sol = got["scenario"], got["model"], got["solution"]
    c, d, lo, c_lean, phys = got["cosim"], got["direct"], got["loads"], got["cosim_lean"], got["physics"]
    columns = len(sc.record)
    n = sc.n_steps
    print(f"{Path(args.scenario).name}: {n} steps; {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, numpy {np.__version__}; medians of {args.repeat}\n")
    print("| | s | us per step |\n|---|---:|---:|")
    print(f"| co-simulation stepping (3 FMUs, fmpy), recording {columns} variables as the scenario does | "
          f"{c:.4f} | {1e6 * c / n:.1f} |")
    print(f"| co-simulation stepping, recording structure.q and dq only (what the direct solution returns) | "
          f"{c_lean:.4f} | {1e6 * c_lean / n:.1f} |")
    print(f"| the FMUs' physics alone, called per step as the slaves call it (no FMI, no master) | "
          f"{phys:.4f} | {1e6 * phys / n:.1f} |")
    print(f"| direct: BET loads at every stage instant, vectorised | {lo:.4f} | {1e6 * lo / n:.1f} |")
    print(f"| direct: Eq. 18 stepped (Gauss-Legendre RK, order 4) | {d - lo:.4f} | {1e6 * (d - lo) / n:.1f} |")
    print(f"| direct, total | {d:.4f} | {1e6 * d / n:.1f} |")
    print(f"\n**ratio co-simulation / direct: {c_lean / d:.1f}** with the same outputs, {c / d:.1f} recording "
          f"all {columns} variables (target of issue 18: 3); the physics alone / direct: {phys / d:.1f} "
          f"(FMI and the master: {1e6 * (c_lean - phys) / n:.0f} us a step)")
    with tempfile.TemporaryDirectory() as out:
        result = Master(sc).run(Path(out))
        inst = m.instances["structure"]
        worst = 0.0
        for k in range(m.wing.n_modes):
            ours = as_complex(harmonics(result.time, result.column(f"{inst}.q[{k + 1}]"), sc.period, (1, 3)))
            theirs = as_complex(harmonics(sol["time"], sol["q"][:, k], sc.period, (1, 3)))
            worst = max([worst] + [abs(ours[o] - theirs[o]) / abs(theirs[o]) for o in (1, 3)])
        q_end = np.array([result.column(f"{inst}.q[{k + 1}]")[-1] for k in range(m.wing.n_modes)])
    replay = float(np.abs(got["q_end"] - q_end).max() / np.abs(q_end).max())
    print(f"the physics alone against the co-simulation, q at the end: {replay:.1e} of its largest value")
    print(f"co-simulation against direct, worst q_k harmonic: {worst:.2e} (both against the monolithic "
          f"solution: tests/test_direct.py, tests/test_accuracy_targets.py)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
