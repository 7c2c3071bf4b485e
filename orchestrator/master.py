"""The co-simulation master: instantiate, initialise in dependency order, step, record.

Schemes:
  gauss-seidel  FMUs step one after another in the order of ``graph.stepping_order``; each takes
                the outputs its sources have just produced (their end-of-step values).
  jacobi        all inputs are set from the outputs at the start of the step, then every FMU
                steps; FMUs could run in parallel, at the price of a one-step lag per connection.
  implicit      as gauss-seidel, but the FMUs of each feedback loop are stepped again and again
                from their state saved at the start of the step until the fed-back values
                converge (orchestrator.coupling: convergence measures, accelerations).
"""
from __future__ import annotations

import json
import time as clock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .coupling import ConvergenceMeasure, make_acceleration
from .fmi import FmuError, FmuInstance, RealPort
from .graph import stepping_order, strongly_connected_components
from .harmonics import harmonics
from .scenario import Scenario


class RunError(RuntimeError):
    """A run that stopped early; what was computed up to then has been written."""

    def __init__(self, message: str, out_dir: Path, steps_done: int):
        self.out_dir, self.steps_done = out_dir, steps_done
        super().__init__(message)


@dataclass
class RunResult:
    out_dir: Path
    time: np.ndarray
    columns: list[str]
    values: np.ndarray            # (n_samples, n_columns)
    summary: dict = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(name)]


class Master:
    """Runs one scenario; ``run`` may be called once."""

    def __init__(self, scenario: Scenario):
        self.sc = scenario
        nodes = list(scenario.fmus)
        edges = {(c.source, c.target) for c in scenario.connections}
        self.order = stepping_order(nodes, edges)
        self.loops = [c for c in strongly_connected_components(nodes, edges) if len(c) > 1]
        self.instances: dict[str, FmuInstance] = {}
        self.implicit_stats = None

    # --- set-up --------------------------------------------------------------------------
    def _instantiate(self) -> None:
        sc = self.sc
        for name in self.order:
            inst = FmuInstance(sc.fmus[name], name)
            self.instances[name] = inst
            inst.call("fmi2SetupExperiment", inst.slave.setupExperiment, None, sc.start, sc.stop)
            for var, value in sc.parameters[name]:
                inst.set_start(var, value)
            inst.call("fmi2EnterInitializationMode", inst.slave.enterInitializationMode)

    def _ports(self):
        """One output read and one input write per instance and step.

        Returns the readers (instance -> port of every output that is connected or recorded),
        the inputs (instance -> (port, [(source reader, source indices, input indices)])) and,
        for the recorded columns, (reader, index) pairs.
        """
        sc = self.sc
        wanted = {n: [] for n in self.order}
        for c in sc.connections:
            wanted[c.source] += [v.vr for v in c.source_vars]
        for inst, var in sc.record:
            if var.type == "Real":
                wanted[inst].append(var.vr)
        readers = {n: RealPort(self.instances[n], sorted(set(vrs))) for n, vrs in wanted.items() if vrs}
        inputs = {}
        for n in self.order:
            conns = [c for c in sc.connections if c.target == n]
            if not conns:
                continue
            dst_vrs = [v.vr for c in conns for v in c.target_vars]
            port = RealPort(self.instances[n], dst_vrs)
            gathers = []
            for src in dict.fromkeys(c.source for c in conns):
                r = readers[src]
                pairs = [(r.index[sv.vr], port.index[dv.vr]) for c in conns if c.source == src
                         for sv, dv in zip(c.source_vars, c.target_vars)]
                gathers.append((r, np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])))
            inputs[n] = (port, gathers)
        columns, picks = [], []
        for inst, var in sc.record:
            if var.type == "Real":
                columns.append(f"{inst}.{var.name}")
                picks.append((readers[inst], readers[inst].index[var.vr]))
        return readers, inputs, columns, picks

    # --- the run -------------------------------------------------------------------------
    def run(self, out_dir: Path) -> RunResult:
        sc = self.sc
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        t_wall0 = clock.perf_counter()
        times = sc.start + sc.step * np.arange(sc.n_steps + 1)
        columns, values, done = [], np.zeros((0, 0)), -1
        error = None
        try:
            self._instantiate()
            readers, inputs, columns, picks = self._ports()
            n_rec = len(columns)
            if sc.scheme == "implicit":
                columns = columns + ["coupling.iterations", "coupling.residual"]
            values = np.full((sc.n_steps + 1, len(columns)), np.nan)
            if sc.scheme == "implicit":
                values[0, n_rec:] = 0.0
            # Recorded columns come from the readers' buffers, grouped per reader.
            groups = []
            for r in readers.values():
                cols = [j for j, (rr, _) in enumerate(picks) if rr is r]
                if cols:
                    groups.append((r.values, np.array([picks[j][1] for j in cols]), np.array(cols)))

            def set_inputs(name):
                port, gathers = inputs[name]
                for r, src, dst in gathers:
                    port.values[dst] = r.values[src]
                port.write()

            def record(k):
                row = values[k, :n_rec]
                for buf, src, dst in groups:
                    row[dst] = buf[src]
                if not np.isfinite(row).all():
                    bad = columns[int(np.argmax(~np.isfinite(row)))]
                    raise FmuError(bad.split(".")[0], f"output {bad}", 3, times[k],
                                   [f"{bad} = {row[columns.index(bad)]} is not finite"])

            for name in self.order:                       # initialise in dependency order
                if name in inputs:
                    set_inputs(name)
                inst = self.instances[name]
                inst.time = sc.start
                inst.call("fmi2ExitInitializationMode", inst.slave.exitInitializationMode)
                if name in readers:
                    readers[name].read()
            record(0)
            done = 0
            t_step0 = clock.perf_counter()
            h = sc.step
            steps = [(self.instances[n], inputs.get(n), readers.get(n)) for n in self.order]
            if sc.scheme == "gauss-seidel":
                for k in range(sc.n_steps):
                    t = times[k]
                    for inst, inp, reader in steps:
                        if inp is not None:
                            port, gathers = inp
                            for r, src, dst in gathers:
                                port.values[dst] = r.values[src]
                            port.write()
                        inst.do_step(t, h)
                        if reader is not None:
                            reader.read()
                    record(k + 1)
                    done = k + 1
            elif sc.scheme == "implicit":
                loop = ImplicitLoop(self, readers, inputs, columns)
                self.implicit_stats = loop.stats
                for k in range(sc.n_steps):
                    t = times[k]
                    for unit in loop.units:
                        if isinstance(unit, list):
                            loop.step(unit, t, h, set_inputs)
                        else:
                            inst, inp, reader = unit
                            if inp is not None:
                                set_inputs(inst.name)
                            inst.do_step(t, h)
                            if reader is not None:
                                reader.read()
                    record(k + 1)
                    loop.record(values, k + 1)
                    done = k + 1
            else:
                for k in range(sc.n_steps):
                    t = times[k]
                    for name in inputs:
                        set_inputs(name)
                    for inst, _, reader in steps:
                        inst.do_step(t, h)
                    for reader in readers.values():
                        reader.read()
                    record(k + 1)
                    done = k + 1
            stepping = clock.perf_counter() - t_step0
        except (FmuError, CouplingDiverged) as exc:
            error = exc
            stepping = None
        finally:
            for inst in self.instances.values():
                inst.free()
        wall = clock.perf_counter() - t_wall0

        n_rows = done + 1
        result = RunResult(out_dir, times[:n_rows], columns, values[:n_rows])
        result.summary = run_summary(sc, result, wall, stepping, error, self.order)
        if self.implicit_stats is not None:
            result.summary["implicit"] = self.implicit_stats.summary(sc)
        write_results(result)
        if error is not None:
            kept = (f"the {done} steps computed before are in {out_dir / 'results.csv'}" if done > 0
                    else "nothing had been computed yet")
            raise RunError(f"{sc.file}: run stopped: {error}; {kept}", out_dir, max(done, 0))
        return result

class CouplingDiverged(RuntimeError):
    """An implicit step that did not converge, with on_divergence = "stop"."""


@dataclass
class ImplicitStats:
    iterations: list = field(default_factory=list)
    residuals: list = field(default_factory=list)
    not_converged: list = field(default_factory=list)

    def summary(self, sc: Scenario) -> dict:
        it, res = np.array(self.iterations or [0]), np.array(self.residuals or [0.0])
        st = sc.implicit
        return {"acceleration": st.acceleration, "relaxation": st.relaxation,
                "max_iterations": st.max_iterations, "relative_tolerance": st.relative_tolerance,
                "absolute_tolerance": st.absolute_tolerance, "reuse": st.reuse,
                "iterations": {"mean": float(it.mean()), "max": int(it.max()), "total": int(it.sum())},
                "residual": {"mean": float(res.mean()), "max": float(res.max())},
                "not_converged": {"count": len(self.not_converged), "first": self.not_converged[:20]}}


class ImplicitLoop:
    """The implicit iteration of each feedback loop within a communication step."""

    def __init__(self, master: "Master", readers: dict, inputs: dict, columns: list[str]):
        sc = master.sc
        self.master, self.sc, self.readers = master, sc, readers
        self.settings = st = sc.implicit
        self.measure = ConvergenceMeasure(st.relative_tolerance, st.absolute_tolerance)
        in_loop = {n: i for i, loop in enumerate(master.loops) for n in loop}
        self.units, seen = [], set()
        for n in master.order:
            if n in in_loop:
                i = in_loop[n]
                if i not in seen:
                    seen.add(i)
                    self.units.append([m for m in master.order if in_loop.get(m) == i])
            else:
                self.units.append((master.instances[n], inputs.get(n), readers.get(n)))
        self.plans = {}
        for unit in self.units:
            if isinstance(unit, list):
                self.plans[tuple(unit)] = self._plan(unit)
        self.stats = ImplicitStats()
        self.last = (0, 0.0)

    def _plan(self, loop: list[str]):
        """Which reader entries are the loop's coupling data, grouped by variable."""
        sc, members = self.sc, set(loop)
        fed = [(c.source, v) for c in sc.connections if c.source in members and c.target in members
               for v in c.source_vars]
        if self.settings.accelerated:
            wanted = set()
            for ref in self.settings.accelerated:
                inst, _, name = ref.partition(".")
                wanted |= {(inst, v.name) for v in sc.fmus[inst].lookup(name)}
            fed = [(i, v) for i, v in fed if (i, v.name) in wanted]
        entries, groups, start = [], [], 0
        by_group: dict[tuple[str, str], list] = {}
        for inst, var in dict.fromkeys(fed):
            by_group.setdefault((inst, var.name.split("[")[0]), []).append((inst, var))
        for items in by_group.values():
            for inst, var in items:
                r = self.readers[inst]
                entries.append((r, r.index[var.vr]))
            groups.append(slice(start, start + len(items)))
            start += len(items)
        accel = make_acceleration(self.settings.acceleration, self.settings.relaxation,
                                  int(self.settings.reuse), self.settings.filter)
        return entries, groups, accel

    def step(self, loop: list[str], t: float, h: float, set_inputs) -> None:
        entries, groups, accel = self.plans[tuple(loop)]
        inst = [self.master.instances[n] for n in loop]
        readers = [self.readers.get(n) for n in loop]
        saved = [i.get_state() for i in inst]
        x = np.array([r.values[j] for r, j in entries])
        converged, worst, k = False, np.inf, 0
        try:
            for k in range(1, int(self.settings.max_iterations) + 1):
                if k > 1:
                    for i, s in zip(inst, saved):
                        i.set_state(s)
                for (r, j), v in zip(entries, x):
                    r.values[j] = v
                for i, n, r in zip(inst, loop, readers):
                    set_inputs(n)
                    i.do_step(t, h)
                    if r is not None:
                        r.read()
                hx = np.array([r.values[j] for r, j in entries])
                if k == 1:
                    scale = np.ones_like(hx)
                    for g in groups:
                        size = np.abs(hx[g]).max()
                        scale[g] = 1.0 / size if size > 0 else 1.0
                    accel.start_step(scale)
                converged, worst = self.measure.check(hx - x, hx, groups)
                if converged:
                    break
                x = accel.next(x, hx)
        finally:
            for i, s in zip(inst, saved):
                i.free_state(s)
        accel.end_step()
        self.stats.iterations.append(k)
        self.stats.residuals.append(worst)
        self.last = (k, worst)
        if not converged:
            self.stats.not_converged.append({"time": t + h, "residual": worst})
            if self.settings.on_divergence == "stop":
                raise CouplingDiverged(f"implicit coupling of {', '.join(loop)} did not converge in the step "
                                       f"to t = {t + h:.9g} s: relative residual {worst:.3g} after {k} iterations "
                                       f"(relative_tolerance {self.settings.relative_tolerance:g})")

    def record(self, values: np.ndarray, k: int) -> None:
        values[k, -2], values[k, -1] = self.last


def run_summary(sc: Scenario, result: RunResult, wall: float, stepping, error, order,
                kind: str = "co-simulation") -> dict:
    """What summary.json holds: the run, its timing, and the harmonics over the last wingbeat."""
    summary = {
        "scenario": str(sc.file), "title": sc.title, "kind": kind,
        "status": "completed" if error is None else "failed",
        "error": None if error is None else str(error),
        "fmus": {n: {"file": str(sc.fmu_files[n]),
                     "model": sc.fmus[n].model_description.modelName,
                     "guid": sc.fmus[n].model_description.guid} for n in sc.fmus},
        "coupling": {"scheme": sc.scheme, "order": list(order),
                     "connections": [c.text for c in sc.connections]},
        "time": {"start": sc.start, "stop": sc.stop, "step": sc.step, "steps": sc.n_steps,
                 "steps_done": max(int(result.time.size) - 1, 0)},
        "flap_frequency": sc.flap_frequency, "period": sc.period,
        "wall_time": {"total_s": wall, "stepping_s": stepping,
                      "per_step_us": None if stepping is None else 1e6 * stepping / max(sc.n_steps, 1)},
        "harmonics": {},
    }
    if sc.period and error is None:
        for inst, var in sc.harmonics:
            name = f"{inst}.{var.name}"
            h = harmonics(result.time, result.column(name), sc.period, sc.orders)
            if h is not None:
                summary["harmonics"][name] = h
    return summary


def write_results(result: RunResult) -> None:
    out = result.out_dir
    header = ",".join(["time"] + result.columns)
    data = np.column_stack([result.time, result.values]) if result.columns else result.time[:, None]
    np.savetxt(out / "results.csv", data, delimiter=",", header=header, comments="", fmt="%.17g")
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2, allow_nan=False,
                                                 default=_json_default) + "\n")


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    raise TypeError(type(x).__name__)

