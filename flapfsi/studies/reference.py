"""A scenario's model (flapfsi.system), checked to be one the studies solve, and
the monolithic reference run of it (``flapfsi reference``)."""
from __future__ import annotations

import dataclasses
import time as clock
from pathlib import Path

import numpy as np

from flapfsi.orchestrator import interrupts
from flapfsi.orchestrator.master import RunInterrupted, RunResult, new_recorder, run_summary
from flapfsi.orchestrator.scenario import Scenario
from flapfsi.studies.model import SystemModel
from flapfsi.studies.monolithic import solve_model
from flapfsi.system import SystemModelError, system_model

WIRING = {("kinematics", "Omega", "aero", "Omega"), ("kinematics", "dOmega", "aero", "dOmega"),
          ("kinematics", "Omega", "structure", "Omega"), ("kinematics", "dOmega", "structure", "dOmega"),
          ("aero", "Q", "structure", "Q")}
MODAL_FORCE = {("aero", "Q", "structure", "Q"), ("aero", "Q_mean", "structure", "Q")}  # either, the same physics
FEEDBACK = {("structure", v, "aero", v) for v in ("q", "dq", "ddq")}


class NotOneWayScenario(ValueError):
    """The scenario is not the wiring of a kinematics, an aerodynamic model and a structure FMU
    (one-way, or two-way with the structure's q, dq, ddq fed back to a two-way model)."""


def one_way_model(sc: Scenario) -> SystemModel:
    """The scenario's system model (flapfsi.system), checked to be one the studies solve: the
    three roles, an aerodynamic model (not a table), and their wiring."""
    try:
        m = system_model(sc)
    except SystemModelError as exc:
        raise NotOneWayScenario(str(exc)) from None
    roles = m.roles
    missing = [r for r in ("kinematics", "aero", "structure") if r not in roles]
    if missing:
        raise NotOneWayScenario(f"{sc.file}: needs a {', '.join(missing)} FMU; it has "
                                + ", ".join(f"{i} = {r!r}" for i, r in sc.fmu_refs.items()))
    if m.aero is None:
        raise NotOneWayScenario(f"{sc.file}: {roles['aero']} ({sc.fmu_refs[roles['aero']]}) has no aerodynamic "
                                f"model the studies can evaluate (a table replays loads)")
    role_of = {i: r for r, i in roles.items()}
    wired = {(role_of.get(c.source), c.source_vars[0].name.split("[")[0], role_of.get(c.target),
              c.target_vars[0].name.split("[")[0]) for c in sc.connections}
    if wired & MODAL_FORCE:
        wired = wired | {("aero", "Q", "structure", "Q")}
    if not WIRING <= wired:
        raise NotOneWayScenario(f"{sc.file}: not the one-way wiring; missing "
                                + ", ".join(f"{roles[a]}.{b} -> {roles[c]}.{d}" for a, b, c, d in sorted(WIRING - wired)))
    if m.two_way and not FEEDBACK <= wired:
        raise NotOneWayScenario(f"{sc.file}: {roles['aero']}.two_way is on, but the structure's "
                                "q, dq and ddq are not all connected to it")
    if np.any(m.U) and ("kinematics", "V_inf", "aero", "V_inf") not in wired:
        m = dataclasses.replace(m, U=np.zeros(3))   # the model of this wiring never sees the air's velocity
    return m


def _columns(sc: Scenario, m: SystemModel) -> list[tuple[str, str, int | None]]:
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
                role == "structure" and base in ("q", "dq", "ddq", "Q_inertial")) or (role == "aero" and base == "Q"):
            out.append((f"{inst}.{name}", base, k))
        elif role == "aero" and base == "F_N":
            out.append((f"{inst}.{name}", "F_N", None))
    return out


def reference_run(sc: Scenario, out_dir: Path | None, on_progress=None) -> RunResult:
    """The scenario's recorded variables from the monolithic solution, as a run would write them:
    solved a wingbeat at a time (each continuing from the last state), rows streamed to disk
    (``out_dir`` None: kept in memory, as the master keeps a run);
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
    result = (RunResult(None, rec.columns, summary, *rec.rows()) if rec.in_memory
              else RunResult(Path(out_dir), rec.columns, summary))
    if signum is not None:
        where = rec.results or "the error's result (RunError.result)"
        exc = RunInterrupted(f"{sc.file}: reference interrupted by {interrupts.name(signum)} at t = {reached:.9g} s; "
                             f"the {k} steps solved before are in {where}", out_dir, k, signum)
        exc.result = result if rec.in_memory else None
        raise exc
    return result
