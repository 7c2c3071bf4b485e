"""Reference results in the layout of the FMI cross-check repository, so that an importing tool
can verify its own import of each FMU:

    <out>/fmus/2.0/cs/linux64/flapfsi/<version>/<Model>/
        <Model>.fmu  <Model>_ref.csv  <Model>_in.csv (FMUs with inputs)  <Model>_ref.opt  ReadMe.md

Two wingbeats of hover at 100 steps per wingbeat. The kinematics driver runs alone; the BET
load takes the driver's reference as its input, the structure the driver's and the BET load's.
Inputs are sampled at every communication point and belong to the start of the step (FMI
semantics; the structure's ``inputs_at_step_end`` stays false).
"""
from __future__ import annotations

import shutil
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.util import write_csv

START, STOP, STEP, REL_TOL = 0.0, 0.08, 4e-4, 1e-6
INPUTS_FROM = {"kinematics": [], "bet": ["kinematics"], "structure": ["kinematics", "bet"]}


def _version() -> str:
    try:
        return version("flapfsi")
    except PackageNotFoundError:
        return "0"


def _inputs(md, refs: list[np.ndarray]) -> np.ndarray | None:
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    if not names:
        return None
    t = refs[0]["time"]
    table = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in names])
    table["time"] = t
    for n in names:
        src = next((r for r in refs if n in r.dtype.names), None)
        table[n] = src[n] if src is not None else 0.0     # e.g. the BET FMU's two-way inputs
    return table


def write_crosscheck(fmus: dict[str, Path], out: Path) -> dict[str, Path]:
    """Write the cross-check folders for the FMUs ``{"kinematics": ..., "bet": ..., "structure": ...}``."""
    base = Path(out) / "fmus" / "2.0" / "cs" / "linux64" / "flapfsi" / _version()
    refs, written = {}, {}
    for role in ("kinematics", "bet", "structure"):
        fmu = Path(fmus[role])
        md = read_model_description(str(fmu))
        model = md.coSimulation.modelIdentifier
        folder = base / model
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy2(fmu, folder / f"{model}.fmu")
        table = _inputs(md, [refs[r] for r in INPUTS_FROM[role]]) if INPUTS_FROM[role] else None
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        result = simulate_fmu(str(fmu), start_time=START, stop_time=STOP, step_size=STEP,
                              output_interval=STEP, input=table, output=outputs)
        refs[role] = result
        write_csv(str(folder / f"{model}_ref.csv"), result)
        if table is not None:
            write_csv(str(folder / f"{model}_in.csv"), table)
        (folder / f"{model}_ref.opt").write_text(
            f"StartTime, {START}\nStopTime, {STOP}\nStepSize, {STEP}\nRelTol, {REL_TOL}\n")
        (folder / "ReadMe.md").write_text(
            f"# {model}\n\nflapfsi {_version()}: {md.description}\n\n"
            f"Reference: fmpy, fixed communication step {STEP} s from {START} s to {STOP} s"
            + (f"; inputs from `{model}_in.csv`, set at the start of each step." if table is not None else ".")
            + "\n")
        written[role] = folder
    return written
