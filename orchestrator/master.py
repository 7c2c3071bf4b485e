"""The co-simulation master: check the output folder, instantiate, initialise in dependency
order, step with the scenario's coupling scheme (orchestrator.schemes), record (orchestrator.
recorder), and say how the run ended.
"""
from __future__ import annotations

import math
import time as clock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from . import interrupts
from .fmi import FmuError, FmuInstance, InstancePool, SimulationEnded
from .graph import stepping_order, strongly_connected_components
from .outputs import OutputError
from .recorder import RESULTS, Recorder, read_results
from .scenario import Scenario
from .schemes import SCHEMES, CouplingDiverged, Ports, Scheme


class RunError(RuntimeError):
    """A run that stopped early; what was computed up to then has been written (into
    ``out_dir``), or, for a run kept in memory, is ``result`` (a RunResult, else None)."""

    def __init__(self, message: str, out_dir: Path | None, steps_done: int):
        self.out_dir, self.steps_done = out_dir, steps_done
        self.result: RunResult | None = None
        super().__init__(message)


class RunInterrupted(RunError):
    """A run stopped by SIGINT or SIGTERM; everything computed until then has been written."""

    def __init__(self, message: str, out_dir: Path, steps_done: int, signum: int):
        super().__init__(message, out_dir, steps_done)
        self.signum = signum
        self.exit_code = 128 + signum


class RunDiverged(RunError):
    """A run whose recorded harmonic variables still grow over the last period."""


GROWTH_LIMIT = 2.0     # max |x| over the last period against the one before: beyond, not periodic
MAX_INITIAL_SWEEPS = 50   # sweeps of a feedback loop's initial values in initialization mode


@dataclass
class RunResult:
    """A finished run: its folder, recorded columns and summary. The time series are read back
    from results.csv on first use (a run keeps only the last period in memory); a run without a
    folder holds them (``out_dir`` None; its Strings by row in ``texts``)."""

    out_dir: Path | None
    columns: list[str]
    summary: dict = field(default_factory=dict)
    _data: np.ndarray | None = field(default=None, repr=False)
    texts: list | None = field(default=None, repr=False)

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
    """The results.csv columns of a scenario, after ``time``: the recorded variables, then what
    the coupling scheme records of each step."""
    return [f"{inst}.{var.name}" for inst, var in sc.record] + list(SCHEMES[sc.scheme].columns)


def new_recorder(sc: Scenario, out_dir: Path | None, columns: list[str], what: str, kept=(),
                 keep_rows: bool = True) -> Recorder:
    types = {f"{inst}.{var.name}": var.type for inst, var in sc.record if var.type != "Real"}
    return Recorder(None if out_dir is None else Path(out_dir), columns, sc.n_steps + 1, what,
                    harmonic_columns=[f"{i}.{v.name}" for i, v in sc.harmonics],
                    period=sc.period, step=sc.step, kept_columns=kept, keep_rows=keep_rows, column_types=types)


class SummarySection(Protocol):
    """What a run's summary gains from its last period, computed by a caller that knows what
    the variables mean (flapfsi.physical: forces, power, deformation): ``summary[name] =
    section(t, values)`` with the ``columns`` it asks for (those recorded) over the last period."""

    name: str
    columns: list[str]

    def __call__(self, t: np.ndarray, values: dict[str, np.ndarray]) -> dict: ...


def add_sections(summary: dict, rec: Recorder, sections) -> list[str]:
    """Each section's entry in the summary of a completed run; a section that fails is a
    warning (returned), never a lost run."""
    last = rec.last_period()
    problems = []
    for section in sections if last is not None and summary["status"] == "completed" else ():
        try:
            summary[section.name] = section(*last)
        except Exception as exc:  # noqa: BLE001 - post-processing must not lose what was computed
            problems.append(f"{section.name} not computed: {type(exc).__name__}: {exc}")
    return problems


class Master:
    """Runs one scenario; ``run`` may be called once."""

    def __init__(self, scenario: Scenario, pool: InstancePool | None = None, sections=(), keep_rows: bool = True):
        """``pool``: take the FMU instances from it and give them back after the run (a sweep's
        worker: see ``InstancePool``); without one, each run instantiates and frees its own.
        ``sections``: SummarySection objects that add to summary.json. ``keep_rows=False``: no
        results.csv, only summary.json (a sweep case: its table row comes from the summary), and
        the outputs only recorded are read over the last two periods alone, the ones it reads."""
        self.sc = scenario
        self.pool = pool
        self.sections = list(sections)
        self.keep_rows = keep_rows
        nodes = list(scenario.fmus)
        edges = {(c.source, c.target) for c in scenario.connections}
        self.order = stepping_order(nodes, edges)
        self.loops = [c for c in strongly_connected_components(nodes, edges) if len(c) > 1]
        self.instances: dict[str, FmuInstance] = {}
        self.scheme: Scheme | None = None
        self.stepping_s: float | None = None
        self.ended: list[FmuInstance] = []            # the FMUs that ended the simulation (fmi2Terminated)
        self.ended_inside: SimulationEnded | None = None
        self.start_warnings: list[str] = []              # said of the run's start (after the scenario's own)

    def run(self, out_dir: Path | None, on_warning=None, on_progress=None) -> RunResult:
        """Run the scenario into ``out_dir`` (None: the results and summary are returned in
        memory only, nothing is written). The folder is checked and locked before any FMU is
        loaded; rows stream to disk; SIGINT/SIGTERM stop the run between steps (RunInterrupted),
        an FMU failure or a write failure stops it with RunError, a run that still grows at its
        end with RunDiverged; in every case what was computed is in results.csv and summary.json.
        ``on_warning(text)`` hears the warnings as they are known (before the first step, and
        at the end); ``on_progress(steps_done, steps)`` about 200 times a run, between steps."""
        sc, t0 = self.sc, clock.perf_counter()
        columns = recorded_columns(sc)
        # From the results file's opening on, a signal is noted and stops the run between steps:
        # an Interrupted from here would leave an open .part and no summary.
        with interrupts.handled(), interrupts.deferred():
            rec = new_recorder(sc, out_dir, columns, f"run of {sc.file}",
                               kept=[c for section in self.sections for c in section.columns], keep_rows=self.keep_rows)
            rec.open()
            rec.warnings[:0] = sc.warnings
            for text in rec.warnings if on_warning else ():
                on_warning(text)
            done, error, unexpected = -1, None, None
            try:
                done = self._step_all(rec, on_progress)
            except (FmuError, CouplingDiverged, OutputError) as exc:
                error, done = exc, rec.rows_added - 1
            except Exception as exc:  # a bug: still leave whole files behind, then let it surface
                error, unexpected, done = exc, exc, rec.rows_added - 1
            finally:
                if self.pool is None:
                    for inst in self.instances.values():
                        inst.free()
            signum = interrupts.clear()
            try:
                ending = self._conclude(rec, done, error, signum, clock.perf_counter() - t0, on_warning)
            finally:                  # a pool's instances are reset only after their warnings are read
                for inst in self.instances.values() if self.pool is not None else ():
                    self.pool.release(inst, reusable=error is None)
        result = (RunResult(None, columns, ending.summary, *rec.rows()) if rec.in_memory
                  else RunResult(Path(out_dir), columns, ending.summary))
        if unexpected is not None:
            if rec.in_memory:          # a bug, or a callback's own error: what was computed goes with it
                unexpected.result = result
                unexpected.add_note(f"flapfsi: the {max(rec.rows_written - 1, 0)} steps computed until then are "
                                    f"in this exception's result")
            raise unexpected
        ending.raise_if_stopped(result)
        return result

    def _step_all(self, rec: Recorder, on_progress=None) -> int:
        """Initialise and step every FMU, recording each row; returns the steps done (fewer
        than the scenario's when a signal stopped it or an FMU ended the simulation)."""
        sc = self.sc
        for name in self.order:
            inst = (FmuInstance(sc.fmus[name], name) if self.pool is None
                    else self.pool.acquire(sc.fmus[name], name))
            self.instances[name] = inst
            inst.ending = self.ended
            inst.call("fmi2SetupExperiment", inst.slave.setupExperiment, None, sc.start, sc.stop)
            for var, value in sc.parameters[name]:
                inst.set_start(var, value)
            inst.call("fmi2EnterInitializationMode", inst.slave.enterInitializationMode)
        ports = Ports(sc, self.order, self.instances)
        if self.loops:
            self._settle_initial_values(ports, "initialization")
        for name in self.order:                       # initialise in dependency order
            ports.set_inputs(name)
            inst = self.instances[name]
            inst.time = sc.start
            inst.call("fmi2ExitInitializationMode", inst.slave.exitInitializationMode)
            ports.read(name)
        if self.loops:
            self._settle_initial_values(ports, "step")
        self.scheme = scheme = SCHEMES[sc.scheme](sc, self.order, self.loops, self.instances, ports)
        sample = Sampler(sc, ports, rec, scheme)
        sample(0)
        # Keeping no rows, a run needs only the last ones its summary reads: before those, the
        # steps read what the FMUs pass on and no more (a sweep case's step: about 30 % less).
        first_row = 1 if rec.keep_rows else max(1, rec.n_rows - rec.window_rows)
        t_step0, k = clock.perf_counter(), 0
        every = max(1, sc.n_steps // 200) if on_progress is not None else sc.n_steps + 1
        grid, ended = sc.time, self.ended
        try:
            for k in range(sc.n_steps):
                if interrupts.pending():
                    break
                ports.recording = k + 1 >= first_row
                scheme.step(grid.time_of(k), grid.step_size(k))
                if ended:                             # an FMU ended the simulation at the step's end
                    self._record_end(ports, sample, k + 1)
                    return k + 1
                if ports.recording:
                    sample(k + 1)
                else:
                    rec.skip(grid.time_of(k + 1))
                if (k + 1) % every == 0:
                    on_progress(k + 1, sc.n_steps)
            else:
                k = sc.n_steps
        except SimulationEnded as end:                # inside the step: the row of its end if it is alone
            self.ended_inside = end
            if len(self.order) == 1 and end.time > rec.last_time:
                self._record_end(ports, sample, k + 1, end.time)
                return k + 1
            return k
        finally:
            self.stepping_s = clock.perf_counter() - t_step0
        return k

    def _settle_initial_values(self, ports: Ports, mode: str) -> None:
        """The values of a feedback loop at t = start made consistent: sweep the loop (set each
        FMU's inputs from its sources' outputs, read its outputs) until no value changes. In
        initialization mode (``mode``), so that the FMU that exits first does not take an input
        from a source not read yet (a zeroed buffer); after it, so that an input set from an
        output computed on exit holds that output. A loop that does not settle (an algebraic
        loop) in MAX_INITIAL_SWEEPS is said in a warning."""
        members = [n for n in self.order if any(n in loop for loop in self.loops)]
        if mode == "initialization":
            for name in members:
                ports.read(name)
        before = ports.snapshot()
        for _ in range(MAX_INITIAL_SWEEPS):
            for name in members:
                ports.set_inputs(name)
                ports.read(name)
            now = ports.snapshot()
            if now == before:
                return
            before = now
        if mode != "initialization":
            self.start_warnings.append(
                f"the values of the feedback loop of {', '.join(members)} at t = {self.sc.start:g} s did not settle "
                f"in {MAX_INITIAL_SWEEPS} sweeps (an algebraic loop): that row is the last sweep's")

    def _record_end(self, ports: Ports, sample, k: int, when: float | None = None) -> None:
        """The row of the time an FMU ended the simulation: every output read (a run keeping no
        rows skipped reading some), then recorded at ``when`` (default: the end of step ``k``)."""
        for reader in ports.readers.values():
            reader.read()
        sample(k, when)

    def _ending(self) -> dict | None:
        """How an FMU ended the simulation (fmi2Terminated), for the summary: which, when, what it
        logged last, and where the run's last row is; None if none did."""
        if self.ended_inside is not None:
            end = self.ended_inside
            by, when = self.instances[end.instance], end.time
        elif self.ended:
            by = self.ended[0]
            when = by.ended_at
        else:
            return None
        alone = len(self.order) == 1
        return {"by": by.name, "time": when, "log": by.log[-1] if by.log else None,
                "inside_step": self.ended_inside is not None and not alone}

    def _conclude(self, rec: Recorder, done: int, error, signum, wall: float, on_warning) -> RunEnding:
        """How the run ended, its warnings and summary; summary.json and results.csv written."""
        sc = self.sc
        ended = self._ending() if error is None else None
        if error is not None or done == sc.n_steps or ended is not None:
            signum = None          # a failure is reported as such; a finished run is finished
        status = "failed" if error is not None else ("interrupted" if signum is not None else "completed")
        late = list(self.start_warnings) + [w for inst in self.instances.values() for w in inst.warnings]
        late += self.scheme.warnings() if self.scheme is not None else []
        growing = {n: g for n, g in rec.growth().items() if g > GROWTH_LIMIT} if status == "completed" else {}
        if growing:
            status = "diverged"
            late.append("not periodic: over the last period " + ", ".join(
                f"{n} grew {g:.3g} times" for n, g in growing.items()) + " (an unstable system, or a "
                "step too coarse; for a wing, see flapfsi analyze)")
        rec.warnings.extend(late)
        for text in late if on_warning else ():
            on_warning(text)
        reached = sc.time.time_of(max(done, 0)) if done >= 0 else None
        if ended is not None and rec.last_time is not None:
            reached = rec.last_time
        summary = run_summary(sc, rec, wall=wall, stepping=None if error else self.stepping_s, status=status,
                              error=error, order=self.order, steps_done=max(done, 0), reached=reached, signum=signum)
        summary["ended"] = ended
        extra = self.scheme.summary() if self.scheme is not None else None
        if extra is not None:
            summary["implicit"] = extra
        for text in add_sections(summary, rec, self.sections):
            summary["warnings"].append(text)
            rec.warnings.append(text)
            if on_warning:
                on_warning(text)
        try:
            rec.finish(summary)
        except OutputError as exc:
            error = error or exc
        return RunEnding(sc, rec, summary, status, done, error, signum, reached, late)


class Sampler:
    """Gathers one results row from the outputs read after each step, checks it, records it."""

    def __init__(self, sc: Scenario, ports: Ports, rec: Recorder, scheme: Scheme):
        self.sc, self.rec, self.scheme = sc, rec, scheme
        self.n_vars = len(rec.columns) - len(scheme.columns)
        self.outputs = ports.outputs
        reals = [(j, inst, var) for j, (inst, var) in enumerate(sc.record) if var.type == "Real"]
        self.picks = np.array([ports.offsets[inst] + ports.readers[inst].index[var.vr] for _, inst, var in reals],
                              dtype=np.intp)
        # The other types (a few columns at most): (column, port, index), numbers and Strings apart
        self.real_at = np.array([j for j, _, _ in reals], dtype=np.intp)
        typed = [(j, ports.readers[inst].port_of(var), var) for j, (inst, var) in enumerate(sc.record)
                 if var.type != "Real"]
        self.numbers = [(j, port, port.index[var.vr]) for j, port, var in typed if var.type != "String"]
        self.texts = [(port, port.index[var.vr]) for _, port, var in typed if var.type == "String"]
        self.all_real = not typed
        self.extra = bool(scheme.columns)

    def __call__(self, k: int, t: float | None = None) -> None:
        """The row after ``k`` steps, at ``t`` (default: the grid's time of it)."""
        if t is None:
            t = self.sc.time.time_of(k)
        row = self.rec.next_row()
        if self.all_real:
            np.take(self.outputs, self.picks, out=row[:self.n_vars])
            reals = row[:self.n_vars]
        else:
            reals = np.take(self.outputs, self.picks)
            row[self.real_at] = reals
            for j, port, i in self.numbers:
                row[j] = port.values[i]
            if self.texts:
                self.rec.next_texts([port.values[i] for port, i in self.texts])
        if not math.isfinite(sum(reals.tolist())):   # one sum; inf or nan make it so
            bad_at = int(self.real_at[np.argmax(~np.isfinite(reals))]) if not self.all_real else int(
                np.argmax(~np.isfinite(reals)))
            bad = self.rec.columns[bad_at]
            raise FmuError(bad.split(".")[0], f"output {bad}", 3, t, [f"{bad} = {row[bad_at]} is not finite"])
        if self.extra:
            row[self.n_vars:] = self.scheme.record()
        self.rec.commit(t)


@dataclass
class RunEnding:
    """How a run ended; ``raise_if_stopped`` turns anything but completion into its exception."""

    sc: Scenario
    rec: Recorder
    summary: dict
    status: str
    done: int
    error: Exception | None
    signum: int | None
    reached: float | None
    warnings: list[str]

    def raise_if_stopped(self, result: RunResult | None = None) -> None:
        try:
            self._raise_if_stopped()
        except RunError as exc:
            exc.result = result if self.rec.in_memory else None
            raise

    def _raise_if_stopped(self) -> None:
        sc, out, done = self.sc, self.rec.folder, max(self.done, 0)
        written = max(self.rec.rows_written - 1, 0)        # rows kept, less the initial one
        where, said = ((self.rec.results, "summary.json") if not self.rec.in_memory
                       else ("the error's result (RunError.result)", "its summary"))
        kept = ("a run that keeps no rows" if not self.rec.keep_rows
                else f"the {written} steps computed before are in {where}" if written > 0
                else "nothing had been computed yet" if self.done <= 0
                else f"none of the {self.done} steps computed could be written to {where}")
        if self.error is not None:
            raise RunError(f"{sc.file}: run stopped: {self.error}; {kept}", out, done)
        if self.status == "diverged":
            raise RunDiverged(f"{sc.file}: the run diverged: {self.warnings[-1]}; its results are in "
                              f"{where} ({said}: status diverged)", out, done)
        if self.signum is not None:
            raise RunInterrupted(f"{sc.file}: interrupted by {interrupts.name(self.signum)} at t = {self.reached:.9g} s; "
                                 f"{kept} ({said}: status interrupted)", out, done, self.signum)


def run_summary(sc: Scenario, rec: Recorder, wall: float, stepping, status: str, error, order,
                steps_done: int, reached: float | None, signum: int | None = None,
                kind: str = "co-simulation") -> dict:
    """What summary.json holds: the run, its timing, and the harmonics over the last period."""
    summary = {
        "scenario": str(Path(sc.file).resolve()), "identity": sc.identity, "title": sc.title, "kind": kind,
        "tables": sc.source, "data_dirs": [str(Path(d).resolve()) for d in sc.loaded_with[1]],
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
        "flap_frequency": sc.frequency, "period": sc.period,     # (the summary's key, as the scenario's)
        "wall_time": {"total_s": wall, "stepping_s": stepping,
                      "per_step_us": None if stepping is None else 1e6 * stepping / max(sc.n_steps, 1)},
        "warnings": list(rec.warnings),
        "harmonics": rec.harmonics(sc.period, sc.orders) if sc.period and status == "completed" else {},
    }
    return summary
