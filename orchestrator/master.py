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

import time as clock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import interrupts
from .coupling import ConvergenceMeasure, make_acceleration
from .fmi import FmuError, FmuInstance, RealPort
from .graph import stepping_order, strongly_connected_components
from .outputs import OutputError
from .recorder import RESULTS, Recorder, read_results
from .scenario import Scenario


class RunError(RuntimeError):
    """A run that stopped early; what was computed up to then has been written."""

    def __init__(self, message: str, out_dir: Path, steps_done: int):
        self.out_dir, self.steps_done = out_dir, steps_done
        super().__init__(message)


class RunInterrupted(RunError):
    """A run stopped by SIGINT or SIGTERM; everything computed until then has been written."""

    def __init__(self, message: str, out_dir: Path, steps_done: int, signum: int):
        super().__init__(message, out_dir, steps_done)
        self.signum = signum
        self.exit_code = 128 + signum


class RunDiverged(RunError):
    """A run whose recorded harmonic variables still grow over the last wingbeat."""


GROWTH_LIMIT = 2.0     # max |x| over the last wingbeat against the one before: beyond, not periodic


@dataclass
class RunResult:
    """A finished run: its folder, recorded columns and summary. The time series are read back
    from results.csv on first use (a run keeps only the last wingbeat in memory)."""

    out_dir: Path
    columns: list[str]
    summary: dict = field(default_factory=dict)
    _data: np.ndarray | None = field(default=None, repr=False)

    def _load(self) -> np.ndarray:
        if self._data is None:
            header, self._data = read_results(self.out_dir)
            if header[1:] != self.columns:
                raise RuntimeError(f"{self.out_dir / RESULTS}: columns changed since the run")
        return self._data

    @property
    def time(self) -> np.ndarray:
        return self._load()[:, 0]

    def column(self, name: str) -> np.ndarray:
        return self._load()[:, 1 + self.columns.index(name)]


def recorded_columns(sc: Scenario) -> list[str]:
    """The results.csv columns of a scenario, after ``time``."""
    cols = [f"{inst}.{var.name}" for inst, var in sc.record if var.type == "Real"]
    return cols + (["coupling.iterations", "coupling.residual"] if sc.scheme == "implicit" else [])


def new_recorder(sc: Scenario, out_dir: Path, columns: list[str], what: str) -> Recorder:
    return Recorder(Path(out_dir), columns, sc.n_steps + 1, what,
                    harmonic_columns=[f"{i}.{v.name}" for i, v in sc.harmonics],
                    period=sc.period, step=sc.step)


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
        picks = [(readers[inst], readers[inst].index[var.vr]) for inst, var in sc.record if var.type == "Real"]
        return readers, inputs, picks

    # --- the run -------------------------------------------------------------------------
    def run(self, out_dir: Path, on_warning=None) -> RunResult:
        """Run the scenario into ``out_dir``. The folder is checked and locked before any FMU is
        loaded; rows stream to disk; SIGINT/SIGTERM stop the run between steps (RunInterrupted),
        an FMU failure or a write failure stops it with RunError; in every case what was
        computed is in results.csv and summary.json. ``on_warning(text)`` hears, before the
        first step, what the summary will list under warnings (e.g. very large results)."""
        sc = self.sc
        out_dir = Path(out_dir)
        t_wall0 = clock.perf_counter()
        columns = recorded_columns(sc)
        done, error, stepping, signum, unexpected = -1, None, None, None, None
        with interrupts.handled():
            rec = new_recorder(sc, out_dir, columns, f"run of {sc.file}")
            rec.open()
        rec.warnings[:0] = sc.warnings
        for text in rec.warnings if on_warning else ():
            on_warning(text)
        with interrupts.handled(), interrupts.deferred():
            try:
                done = self._step_all(rec, len(columns))
                stepping = self._stepping_time
            except (FmuError, CouplingDiverged, OutputError) as exc:
                error = exc
                done = rec.rows_added - 1
            except Exception as exc:  # a bug: still leave whole files behind, then let it surface
                error, unexpected = exc, exc
                done = rec.rows_added - 1
            finally:
                for inst in self.instances.values():
                    inst.free()
            signum = interrupts.clear()
            if error is not None or done == sc.n_steps:
                signum = None          # a failure is reported as such; a finished run is finished
            status = "completed" if error is None and signum is None else (
                "failed" if error is not None else "interrupted")
            fmu_warnings = [w for inst in self.instances.values() for w in inst.warnings]
            st = self.implicit_stats
            if st is not None and st.not_converged_count:
                first = st.not_converged[0]
                fmu_warnings.append(f"implicit coupling did not converge in {st.not_converged_count} of {st.steps} "
                                    f"steps (first at t = {first['time']:.6g} s, relative residual "
                                    f"{first['residual']:.3g}; tolerance {sc.implicit.relative_tolerance:g}, "
                                    f"max_iterations {sc.implicit.max_iterations}): the results are not the "
                                    f"implicit solution")
            diverging = {n: g for n, g in rec.growth().items() if g > GROWTH_LIMIT} if status == "completed" else {}
            if diverging:
                status = "diverged"
                fmu_warnings.append("not periodic: over the last wingbeat " + ", ".join(
                    f"{n} grew {g:.3g} times" for n, g in diverging.items()) + " (an unstable mode, or a "
                    "step too coarse; see flapfsi analyze)")
            rec.warnings.extend(fmu_warnings)
            for text in fmu_warnings if on_warning else ():
                on_warning(text)
            reached = sc.start + max(done, 0) * sc.step if done >= 0 else None
            summary = run_summary(sc, rec, wall=clock.perf_counter() - t_wall0, stepping=stepping,
                                  status=status, error=error, order=self.order, steps_done=max(done, 0),
                                  reached=reached, signum=signum)
            if self.implicit_stats is not None:
                summary["implicit"] = self.implicit_stats.summary(sc)
            try:
                rec.finish(summary)
            except OutputError as exc:
                error = error or exc
        if unexpected is not None:
            raise unexpected
        result = RunResult(out_dir, columns, summary)
        kept = (f"the {done} steps computed before are in {rec.results}" if done > 0
                else "nothing had been computed yet")
        if error is not None:
            raise RunError(f"{sc.file}: run stopped: {error}; {kept}", out_dir, max(done, 0))
        if status == "diverged":
            raise RunDiverged(f"{sc.file}: the run diverged: {fmu_warnings[-1]}; its results are in "
                              f"{rec.results} (summary.json: status diverged)", out_dir, max(done, 0))
        if signum is not None:
            raise RunInterrupted(f"{sc.file}: interrupted by {interrupts.name(signum)} at t = {reached:.9g} s; "
                                 f"{kept} (summary.json: status interrupted)", out_dir, max(done, 0), signum)
        return result

    def _step_all(self, rec: Recorder, n_rec: int) -> int:
        """Initialise and step every FMU, recording each row; returns the steps done (fewer
        than the scenario's when a signal stopped it)."""
        sc = self.sc
        self._instantiate()
        readers, inputs, picks = self._ports()
        row = np.zeros(len(rec.columns))
        # Recorded columns come from the readers' buffers, grouped per reader.
        groups = []
        for r in readers.values():
            cols = [j for j, (rr, _) in enumerate(picks) if rr is r]
            if cols:
                groups.append((r.values, np.array([picks[j][1] for j in cols]), np.array(cols)))
        loop = None

        def set_inputs(name):
            port, gathers = inputs[name]
            for r, src, dst in gathers:
                port.values[dst] = r.values[src]
            port.write()

        def record(k):
            for buf, src, dst in groups:
                row[dst] = buf[src]
            t = sc.start + k * sc.step
            if not np.isfinite(row[:n_rec]).all():
                bad = rec.columns[int(np.argmax(~np.isfinite(row[:n_rec])))]
                raise FmuError(bad.split(".")[0], f"output {bad}", 3, t,
                               [f"{bad} = {row[rec.columns.index(bad)]} is not finite"])
            if loop is not None:
                row[n_rec - 2], row[n_rec - 1] = loop.last
            rec.add(t, row)

        for name in self.order:                       # initialise in dependency order
            if name in inputs:
                set_inputs(name)
            inst = self.instances[name]
            inst.time = sc.start
            inst.call("fmi2ExitInitializationMode", inst.slave.exitInitializationMode)
            if name in readers:
                readers[name].read()
        if sc.scheme == "implicit":
            loop = ImplicitLoop(self, readers, inputs)
            self.implicit_stats = loop.stats
        record(0)
        t_step0 = clock.perf_counter()
        h = sc.step
        steps = [(self.instances[n], inputs.get(n), readers.get(n)) for n in self.order]
        k = 0
        for k in range(sc.n_steps):
            if interrupts.pending():
                self._stepping_time = clock.perf_counter() - t_step0
                return k
            t = sc.start + k * h
            if sc.scheme == "gauss-seidel":
                for inst, inp, reader in steps:
                    if inp is not None:
                        port, gathers = inp
                        for r, src, dst in gathers:
                            port.values[dst] = r.values[src]
                        port.write()
                    inst.do_step(t, h)
                    if reader is not None:
                        reader.read()
            elif sc.scheme == "implicit":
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
            else:
                for name in inputs:
                    set_inputs(name)
                for inst, _, reader in steps:
                    inst.do_step(t, h)
                for reader in readers.values():
                    reader.read()
            record(k + 1)
        self._stepping_time = clock.perf_counter() - t_step0
        return sc.n_steps


class CouplingDiverged(RuntimeError):
    """An implicit step that did not converge, with on_divergence = "stop"."""


class ImplicitStats:
    """Running totals of the implicit iteration (bounded memory for any run length)."""

    FIRST = 20

    def __init__(self):
        self.steps = self.total = self.max_iterations = 0
        self.residual_sum = self.residual_max = 0.0
        self.not_converged_count = 0
        self.not_converged: list = []          # the first FIRST of them

    def add(self, iterations: int, residual: float, converged: bool, t_end: float) -> None:
        self.steps += 1
        self.total += iterations
        self.max_iterations = max(self.max_iterations, iterations)
        self.residual_sum += residual
        self.residual_max = max(self.residual_max, residual)
        if not converged:
            self.not_converged_count += 1
            if len(self.not_converged) < self.FIRST:
                self.not_converged.append({"time": t_end, "residual": residual})

    def summary(self, sc: Scenario) -> dict:
        n = max(self.steps, 1)
        st = sc.implicit
        return {"acceleration": st.acceleration, "relaxation": st.relaxation,
                "max_iterations": st.max_iterations, "relative_tolerance": st.relative_tolerance,
                "absolute_tolerance": st.absolute_tolerance, "reuse": st.reuse,
                "iterations": {"mean": self.total / n, "max": self.max_iterations, "total": self.total},
                "residual": {"mean": self.residual_sum / n, "max": self.residual_max},
                "not_converged": {"count": self.not_converged_count, "first": self.not_converged}}


class ImplicitLoop:
    """The implicit iteration of each feedback loop within a communication step."""

    def __init__(self, master: "Master", readers: dict, inputs: dict):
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
        self.stats.add(k, worst, converged, t + h)
        self.last = (k, worst)
        if not converged:
            if self.settings.on_divergence == "stop":
                raise CouplingDiverged(f"implicit coupling of {', '.join(loop)} did not converge in the step "
                                       f"to t = {t + h:.9g} s: relative residual {worst:.3g} after {k} iterations "
                                       f"(relative_tolerance {self.settings.relative_tolerance:g})")


def run_summary(sc: Scenario, rec: Recorder, wall: float, stepping, status: str, error, order,
                steps_done: int, reached: float | None, signum: int | None = None,
                kind: str = "co-simulation") -> dict:
    """What summary.json holds: the run, its timing, and the harmonics over the last wingbeat."""
    summary = {
        "scenario": str(sc.file), "title": sc.title, "kind": kind,
        "status": status,
        "error": None if error is None else str(error),
        "interrupted_by": None if signum is None else interrupts.name(signum),
        "fmus": {n: {"file": str(sc.fmu_files[n]),
                     "model": sc.fmus[n].model_description.modelName,
                     "guid": sc.fmus[n].model_description.guid} for n in sc.fmus},
        "coupling": {"scheme": sc.scheme, "order": list(order),
                     "connections": [c.text for c in sc.connections]},
        "time": {"start": sc.start, "stop": sc.stop, "step": sc.step, "steps": sc.n_steps,
                 "steps_done": steps_done, "reached": reached},
        "flap_frequency": sc.flap_frequency, "period": sc.period,
        "wall_time": {"total_s": wall, "stepping_s": stepping,
                      "per_step_us": None if stepping is None else 1e6 * stepping / max(sc.n_steps, 1)},
        "warnings": list(rec.warnings),
        "harmonics": rec.harmonics(sc.period, sc.orders) if sc.period and status == "completed" else {},
    }
    return summary
