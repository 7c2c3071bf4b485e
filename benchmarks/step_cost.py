"""Where a co-simulation step goes: the physics, the slaves' Python side, FMI and the master.

    .venv/bin/python benchmarks/step_cost.py [SCENARIO] [--repeat N]

Three timings of the same Gauss-Seidel hover run, recording the structure's q and dq only (what
the direct solution returns), medians of N taken in turn:

- the FMUs' physics alone (benchmarks/limit.py's replay: the functions of flapfsi.fmus the slaves
  call, called as they call them, no FMI);
- the slaves driven in this process, without FMI: the slave classes the FMUs ship, set up from
  their resources as the FMUs are, stepped through the Python methods pythonfmu's C++ side calls
  (``set_real``, ``do_step``, ``get_real``) in the master's order with its connections;
- the co-simulation through FMI (fmpy, ctypes, the native shim, pythonfmu) with the master.

The differences are what each layer adds: the slaves' Python side (variable access, checks,
input samples, state bookkeeping) over the physics, and FMI with the master over the slaves.
The slaves' q at the end is checked against the co-simulation's. Writes nothing; prints
Markdown for docs/benchmarks.md.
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

from fmpy import extract  # noqa: E402
from hover_speed import stepping_time  # noqa: E402
from limit import lean_scenario, physics_per_step  # noqa: E402

from flapfsi.fmus.build import role_of_model  # noqa: E402
from flapfsi.library import FlapFsiLibrary  # noqa: E402
from flapfsi.orchestrator.graph import stepping_order  # noqa: E402
from flapfsi.orchestrator.scenario import load_scenario  # noqa: E402
from flapfsi.studies.reference import one_way_model  # noqa: E402


def slaves_in_process(sc, folder: Path):
    """The scenario's slaves made from their FMUs' resources, parameters set, initialised; and
    the stepping plan: per instance in the master's order, (slave, [(input vrs, source slave,
    source vrs)])."""
    slaves = {}
    for inst, loaded in sc.fmus.items():
        role = role_of_model(loaded.model_description.modelName)
        unzipped = extract(str(sc.fmu_files[inst]), unzipdir=str(folder / inst))
        slave = role.slave_class()(instance_name=inst, resources=str(Path(unzipped) / "resources"))
        slave.setup_experiment(sc.start)
        for var, value in sc.parameters[inst]:
            setter = {"Real": slave.set_real, "Integer": slave.set_integer, "Boolean": slave.set_boolean,
                      "String": slave.set_string}[var.type]
            setter([var.vr], [value])
        slaves[inst] = slave
    order = stepping_order(list(sc.fmus), {(c.source, c.target) for c in sc.connections})
    plan = []
    for inst in order:
        wires = [([v.vr for v in c.target_vars], slaves[c.source], [v.vr for v in c.source_vars])
                 for c in sc.connections if c.target == inst]
        plan.append((slaves[inst], wires))
    for slave in slaves.values():
        slave.enter_initialization_mode()
    for slave, wires in plan:                 # t = start: inputs from the sources' initial outputs
        for target, source, vrs in wires:
            slave.set_real(target, source.get_real(vrs))
    for slave in slaves.values():
        slave.exit_initialization_mode()
    return slaves, plan


def slaves_time(sc, structure: str) -> tuple[float, np.ndarray]:
    """Seconds of the slaves stepped in this process (no FMI), and the structure's q at the end."""
    with tempfile.TemporaryDirectory() as tmp:
        slaves, plan = slaves_in_process(sc, Path(tmp))
        q_vrs = [v.vr for v in sc.fmus[structure].lookup("q")]
        dq_vrs = [v.vr for v in sc.fmus[structure].lookup("dq")]
        t0, h = sc.start, sc.step
        started = time.perf_counter()
        for k in range(sc.n_steps):
            t = t0 + k * h
            for slave, wires in plan:
                for target, source, vrs in wires:
                    slave.set_real(target, source.get_real(vrs))
                if not slave.do_step(t, h):
                    raise RuntimeError(f"{slave.instance_name}: do_step at t = {t} failed")
            slaves[structure].get_real(q_vrs + dq_vrs)      # what the lean run records
        seconds = time.perf_counter() - started
        return seconds, np.array(slaves[structure].get_real(q_vrs))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(REPO / "scenarios" / "hover.toml"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    library = FlapFsiLibrary(REPO / "build" / "fmus")
    with tempfile.TemporaryDirectory() as tmp:
        lean = lean_scenario(Path(args.scenario), Path(tmp))
        sc = load_scenario(lean, library)
        m = one_way_model(sc)
        structure = m.instances["structure"]
        physics, slaves, cosim = [], [], []
        for _ in range(args.repeat):
            physics.append(physics_per_step(sc, m)[0])
            seconds, q_slaves = slaves_time(sc, structure)
            slaves.append(seconds)
            cosim.append(stepping_time(lean, library)[0])
        from flapfsi.orchestrator.master import Master
        result = Master(sc).run(None)
    q_cosim = np.array([result.column(f"{structure}.q[{k + 1}]")[-1] for k in range(m.wing.n_modes)])
    n = sc.n_steps
    p, s, c = (statistics.median(x) for x in (physics, slaves, cosim))
    print(f"{Path(args.scenario).name}: {n} steps, recording q and dq; {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, numpy {np.__version__}; medians of {args.repeat}\n")
    print("| | us per step | added by this layer |\n|---|---:|---:|")
    print(f"| the FMUs' physics alone | {1e6 * p / n:.1f} | |")
    print(f"| the slaves driven in this process (no FMI) | {1e6 * s / n:.1f} | {1e6 * (s - p) / n:.1f} (the slaves' "
          f"Python side) |")
    print(f"| the co-simulation: FMI (fmpy, ctypes, shim, pythonfmu) and the master | {1e6 * c / n:.1f} | "
          f"{1e6 * (c - s) / n:.1f} (FMI and the master) |")
    print(f"\nthe slaves in process against the co-simulation, q at the end: "
          f"{np.abs(q_slaves - q_cosim).max() / np.abs(q_cosim).max():.1e} of its largest value")
    return 0


if __name__ == "__main__":
    sys.exit(main())
