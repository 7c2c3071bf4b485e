"""The co-simulation master: instantiate, initialise in dependency order, step, record.

Schemes:
  gauss-seidel  FMUs step one after another in the order of ``graph.stepping_order``; each takes
                the outputs its sources have just produced (their end-of-step values).
  jacobi        all inputs are set from the outputs at the start of the step, then every FMU
                steps; FMUs could run in parallel, at the price of a one-step lag per connection.
"""
from __future__ import annotations

import json
import time as clock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fmi import FmuError, FmuInstance, RealPort
from .graph import stepping_order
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
        self.instances: dict[str, FmuInstance] = {}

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
            values = np.full((sc.n_steps + 1, len(columns)), np.nan)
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
                row = values[k]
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
        except FmuError as exc:
            error = exc
            stepping = None
        finally:
            for inst in self.instances.values():
                inst.free()
        wall = clock.perf_counter() - t_wall0

        n_rows = done + 1
        result = RunResult(out_dir, times[:n_rows], columns, values[:n_rows])
        result.summary = run_summary(sc, result, wall, stepping, error, self.order)
        write_results(result)
        if error is not None:
            kept = (f"the {done} steps computed before are in {out_dir / 'results.csv'}" if done > 0
                    else "nothing had been computed yet")
            raise RunError(f"{sc.file}: run stopped: {error}; {kept}", out_dir, max(done, 0))
        return result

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

