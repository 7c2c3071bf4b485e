"""A scenario's model (flapfsi.studies.model), read back from its built-in FMUs' parameters, and
the monolithic reference run of it (``flapfsi reference``)."""
from __future__ import annotations

import time as clock
from pathlib import Path

import numpy as np

from flapfsi.fmus.bet import AeroCoefficients
from flapfsi.fmus.kinematics import FourierKinematics, default_parameters, kinematics_table
from flapfsi.fmus.wing import WingModel
from flapfsi.library import FlapFsiLibrary
from flapfsi.orchestrator import interrupts
from flapfsi.orchestrator.master import RunInterrupted, RunResult, new_recorder, run_summary
from flapfsi.orchestrator.scenario import Scenario, parameter_values
from flapfsi.studies.model import OneWayModel
from flapfsi.studies.monolithic import solve_model

WIRING = {("kinematics", "Omega", "bet", "Omega"), ("kinematics", "dOmega", "bet", "dOmega"),
          ("kinematics", "Omega", "structure", "Omega"), ("kinematics", "dOmega", "structure", "dOmega"),
          ("bet", "Q", "structure", "Q")}
MODAL_FORCE = {("bet", "Q", "structure", "Q"), ("bet", "Q_mean", "structure", "Q")}  # either, the same physics
FEEDBACK = {("structure", v, "bet", v) for v in ("q", "dq", "ddq")}


class NotOneWayScenario(ValueError):
    """The scenario is not the wiring of the built-in kinematics, BET and structure FMUs (one-way,
    or two-way with the structure's q, dq, ddq fed back to a two-way BET)."""


def _vector(values: dict, name: str, n: int) -> np.ndarray:
    return np.array([values[f"{name}[{k + 1}]"] for k in range(n)], dtype=float)


def one_way_model(sc: Scenario) -> OneWayModel:
    roles = {}
    for inst, ref in sc.fmu_refs.items():
        ref = "bet" if ref == "bet_spanwise" else ref       # the same BET, more outputs
        if ref in ("kinematics", "bet", "structure"):
            if ref in roles:
                raise NotOneWayScenario(f"{sc.file}: two {ref} FMUs ({roles[ref]}, {inst})")
            roles[ref] = inst
    missing = [r for r in ("kinematics", "bet", "structure") if r not in roles]
    if missing:
        raise NotOneWayScenario(f"{sc.file}: needs the built-in {', '.join(missing)} FMU(s); "
                                f"it has {', '.join(f'{i} = {r!r}' for i, r in sc.fmu_refs.items())}")
    role_of = {i: r for r, i in roles.items()}
    wired = {(role_of.get(c.source), c.source_vars[0].name.split("[")[0], role_of.get(c.target),
              c.target_vars[0].name.split("[")[0]) for c in sc.connections}
    if wired & MODAL_FORCE:
        wired = wired | {("bet", "Q", "structure", "Q")}
    if not WIRING <= wired:
        raise NotOneWayScenario(f"{sc.file}: not the one-way wiring; missing "
                                + ", ".join(f"{roles[a]}.{b} -> {roles[c]}.{d}" for a, b, c, d in sorted(WIRING - wired)))
    wing = WingModel.load(FlapFsiLibrary.wing_path(sc.library_table, sc.file.parent))
    k, a, s = (parameter_values(sc, roles[r]) for r in ("kinematics", "bet", "structure"))
    two_way = bool(a.get("two_way", False))
    if two_way and not FEEDBACK <= wired:
        raise NotOneWayScenario(f"{sc.file}: {roles['bet']}.two_way is on, but the structure's "
                                "q, dq and ddq are not all connected to it")
    n = wing.n_modes
    if k.get("table"):
        kinematics = kinematics_table(k["table"], k["f"])
    else:
        kinematics = FourierKinematics({p: k[p] for p in default_parameters() if p in k})
    U = _vector(k, "U", 3) if "U[1]" in k else np.zeros(3)
    if np.any(U) and ("kinematics", "V_inf", "bet", "V_inf") not in wired:
        U = np.zeros(3)             # the BET of this wiring never sees the air's velocity: neither does the model
    return OneWayModel(
        instances=roles, wing=wing, kinematics=kinematics,
        coef=AeroCoefficients(rho=a["rho"], CLmax=a["CLmax"], CDmax=a["CDmax"], CD0=a["CD0"]),
        n_strips=int(a["n_strips"]), f_n=_vector(s, "f_n", n), zeta=_vector(s, "zeta", n),
        q0=_vector(s, "q0", n), dq0=_vector(s, "dq0", n), two_way=two_way, U=U)


def _columns(sc: Scenario, m: OneWayModel) -> list[tuple[str, str, int | None]]:
    """(column, solution key, component) for each recorded variable the monolithic solution has."""
    role_of = {i: r for r, i in m.instances.items()}
    out = []
    for inst, var in sc.record:
        role, name = role_of.get(inst), var.name
        base, _, idx = name.partition("[")
        k = int(idx[:-1]) - 1 if idx else None
        if role == "kinematics" and base in ("alpha", "beta", "gamma"):
            out.append((f"{inst}.{name}", "angles", ("alpha", "beta", "gamma").index(base)))
        elif (role == "kinematics" and base in ("Omega", "dOmega", "V_inf")) or (
                role == "structure" and base in ("q", "dq", "ddq", "Q_inertial")) or (role == "bet" and base == "Q"):
            out.append((f"{inst}.{name}", base, k))
        elif role == "bet" and base == "F_N":
            out.append((f"{inst}.{name}", "F_N", None))
    return out


def reference_run(sc: Scenario, out_dir: Path, on_progress=None) -> RunResult:
    """The scenario's recorded variables from the monolithic solution, as a run would write them:
    solved a wingbeat at a time (each continuing from the last state), rows streamed to disk;
    SIGINT/SIGTERM stop it between wingbeats with what was solved written (RunInterrupted)."""
    t0 = clock.perf_counter()
    m = one_way_model(sc)
    cols = _columns(sc, m)
    sc.record = [(i, v) for i, v in sc.record if f"{i}.{v.name}" in {c for c, _, _ in cols}]
    rec = new_recorder(sc, out_dir, [c for c, _, _ in cols], f"reference of {sc.file}")
    chunk = int(round(sc.period / sc.step)) if sc.period else 100
    q, dq, k, signum = m.q0, m.dq0, 0, None
    with interrupts.handled(), interrupts.deferred():   # from the opening on: noted, stopped between wingbeats
        rec.open()
        while k < sc.n_steps and signum is None:
            n = min(chunk, sc.n_steps - k)
            times = sc.start + sc.step * np.arange(k, k + n + 1)
            sol = solve_model(m, times, q, dq)
            block = np.column_stack([sol[key] if j is None else sol[key][:, j] for _, key, j in cols])
            for i in range(0 if k == 0 else 1, n + 1):
                rec.add(times[i], block[i])
            q, dq, k = sol["q"][-1], sol["dq"][-1], k + n
            if on_progress is not None:
                on_progress(k, sc.n_steps)
            signum = interrupts.pending() if k < sc.n_steps else None
        interrupts.clear()
        status = "completed" if signum is None else "interrupted"
        reached = sc.start + k * sc.step
        summary = run_summary(sc, rec, clock.perf_counter() - t0, None, status, None, ["monolithic"],
                              steps_done=k, reached=reached, signum=signum,
                              kind="monolithic reference (scipy DOP853, rtol 1e-10)")
        rec.finish(summary)
    if signum is not None:
        raise RunInterrupted(f"{sc.file}: reference interrupted by {interrupts.name(signum)} at t = {reached:.9g} s; "
                             f"the {k} steps solved before are in {rec.results}", Path(out_dir), k, signum)
    return RunResult(Path(out_dir), rec.columns, summary)
