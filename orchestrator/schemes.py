"""Coupling schemes: what one communication step does with the FMUs (preCICE's pattern: a scheme,
and for the implicit one an acceleration and a convergence measure, each its own class).

  GaussSeidel  the FMUs step one after another in the graph's order; each takes the outputs its
               sources have just produced (their end-of-step values)
  Jacobi       every input is set from the outputs at the start of the step, then every FMU
               steps (they could run in parallel; a one-step lag per connection)
  Implicit     as Gauss-Seidel, but the FMUs of each feedback loop are stepped again and again
               from their state saved at the start of the step until the fed-back values
               converge (orchestrator.coupling: measures, accelerations)

A scheme sees the FMUs only through ``Ports``: one output read and one input write per instance
and step, through ctypes buffers built once.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from fmpy.fmi2 import fmi2Real

from .coupling import ConvergenceMeasure, make_acceleration
from .fmi import FmuInstance, InstanceReader, RealPort, TypedPort
from .graph import stepping_order, strongly_connected_components
from .scenario import PREDICTORS, Scenario


class CouplingDiverged(RuntimeError):
    """An implicit step that did not converge, with on_divergence = "stop"."""


class Ports:
    """The readers (instance -> port of every output that is connected or recorded) and the
    inputs (instance -> port, with where each input value comes from)."""

    def __init__(self, sc: Scenario, order: list[str], instances: dict[str, FmuInstance]):
        connected = {n: set() for n in order}
        recorded = {n: set() for n in order}
        typed = {n: {} for n in order}         # instance -> vr -> Variable, of the other types read
        for c in sc.connections:
            connected[c.source] |= {v.vr for v in c.source_vars if v.type == "Real"}
            typed[c.source].update({v.vr: v for v in c.source_vars if v.type != "Real"})
        for inst, var in sc.record:
            if var.type == "Real":
                recorded[inst].add(var.vr)
            else:
                typed[inst][var.vr] = var
        # An instance's connected outputs first, then those only recorded: an implicit loop's
        # sweeps read the first part alone (``coupling_readers``), the rest once the step converged.
        wanted = {n: sorted(connected[n]) + sorted(recorded[n] - connected[n]) for n in order}
        wanted = {n: vrs for n, vrs in wanted.items() if vrs or typed[n]}
        # Every output read lives in one array: ``outputs`` (a results row is one gather from it).
        self._whole = (fmi2Real * max(1, sum(map(len, wanted.values()))))()
        self.outputs = np.frombuffer(self._whole, dtype=np.float64)
        self.readers, self.offsets, offset = {}, {}, 0
        # instance -> port of its connected outputs alone (where it has any), and of the rest
        self.coupling_readers, self.rest = {}, {}
        for n, vrs in wanted.items():
            self.readers[n] = RealPort(instances[n], vrs, share=(self._whole, offset)) if vrs else None
            self.offsets[n] = offset
            k = len(connected[n])
            if 0 < k < len(vrs):
                self.coupling_readers[n] = RealPort(instances[n], vrs[:k], share=(self._whole, offset))
                self.rest[n] = RealPort(instances[n], vrs[k:], share=(self._whole, offset + k))
            elif k:
                self.coupling_readers[n] = self.readers[n]
            offset += len(vrs)
            if typed[n]:             # Integer, Enumeration, Boolean, String: read with the Reals, always
                ports = [TypedPort(instances[n], t, sorted(vr for vr, v in typed[n].items() if v.type == t))
                         for t in dict.fromkeys(v.type for v in typed[n].values())]
                self.readers[n] = InstanceReader(self.readers[n], ports)
                self.coupling_readers[n] = InstanceReader(self.coupling_readers.get(n), ports)
        # False: steps read only what the FMUs pass on (a sweep case between its start and the
        # last periods its summary comes from); the outputs only recorded keep older values.
        self.recording = True
        self.inputs = {}
        for n in order:
            conns = [c for c in sc.connections if c.target == n]
            if conns:
                self.inputs[n] = self._input_entry(instances[n], conns)

    def _input_entry(self, instance: FmuInstance, conns) -> tuple:
        """``(Real port, gathers, typed)`` of an instance's inputs: the port written (None
        without Real inputs), for each source reader the Real values taken from it, and for each
        other-typed input port the (source port, source index, input index) it copies."""
        pairs = [(c.source, sv, dv) for c in conns for sv, dv in zip(c.source_vars, c.target_vars)]
        reals = [(src, sv, dv) for src, sv, dv in pairs if dv.type == "Real"]
        port = RealPort(instance, [dv.vr for _, _, dv in reals]) if reals else None
        gathers = []
        for src in dict.fromkeys(src for src, _, _ in reals):
            r = self.readers[src]
            got = [(r.index[sv.vr], port.index[dv.vr]) for s, sv, dv in reals if s == src]
            gathers.append((r, np.array([g[0] for g in got]), np.array([g[1] for g in got])))
        others = [(src, sv, dv) for src, sv, dv in pairs if dv.type != "Real"]
        typed = []
        for t in dict.fromkeys(dv.type for _, _, dv in others):
            mine = [(src, sv, dv) for src, sv, dv in others if dv.type == t]
            target = TypedPort(instance, t, [dv.vr for _, _, dv in mine])
            copies = []
            for src, sv, dv in mine:
                source = self.readers[src].port_of(sv)
                copies.append((source, source.index[sv.vr], target.index[dv.vr]))
            typed.append((target, copies))
        return port, gathers, typed

    def snapshot(self) -> tuple:
        """Every value read so far (Reals and the other types), to tell whether a sweep changed one."""
        typed = tuple(tuple(p.values) for r in self.readers.values() if isinstance(r, InstanceReader) for p in r.typed)
        return tuple(self.outputs.tolist()), typed

    def set_inputs(self, name: str) -> None:
        """Copy the instance's inputs from its sources' last read outputs and write them."""
        entry = self.inputs.get(name)
        if entry is not None:
            write_inputs(entry)

    def read(self, name: str) -> None:
        reader = self.active_readers().get(name)
        if reader is not None:
            reader.read()

    def active_readers(self) -> dict[str, RealPort]:
        """Instance -> the port a step reads: everything wanted, or (not ``recording``) what it passes on."""
        return self.readers if self.recording else self.coupling_readers


def write_inputs(entry) -> None:
    port, gathers, typed = entry
    if port is not None:
        for r, src, dst in gathers:
            port.values[dst] = r.values[src]
        port.write()
    for target, copies in typed:
        for source, i, j in copies:
            target.values[j] = source.values[i]
        target.write()


class Scheme:
    """One communication step of every FMU; ``last`` is what the results record of it."""

    columns: tuple[str, ...] = ()

    def __init__(self, sc: Scenario, order: list[str], loops: list[list[str]], instances: dict, ports: Ports):
        self.sc, self.order, self.instances, self.ports = sc, order, instances, ports
        self.steps = [(instances[n], n) for n in order]

    def step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def record(self) -> tuple:
        return ()

    def summary(self) -> dict | None:
        return None

    def warnings(self) -> list[str]:
        return []


class GaussSeidel(Scheme):
    def __init__(self, sc, order, loops, instances, ports):
        super().__init__(sc, order, loops, instances, ports)
        self.plans = {recording: [(instances[n], ports.inputs.get(n), readers.get(n)) for n in order]
                      for recording, readers in ((True, ports.readers), (False, ports.coupling_readers))}

    def step(self, t, h):
        for inst, inputs, reader in self.plans[self.ports.recording]:
            if inputs is not None:
                write_inputs(inputs)
            inst.do_step(t, h)
            if reader is not None:
                reader.read()


class Jacobi(Scheme):
    def step(self, t, h):
        ports = self.ports
        for name in ports.inputs:
            ports.set_inputs(name)
        for inst, _ in self.steps:
            inst.do_step(t, h)
        for reader in ports.active_readers().values():
            reader.read()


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


class Implicit(Scheme):
    """Gauss-Seidel outside feedback loops; each loop iterated to convergence within the step."""

    columns = ("coupling.iterations", "coupling.residual")

    def __init__(self, sc, order, loops, instances, ports):
        super().__init__(sc, order, loops, instances, ports)
        self.settings = st = sc.implicit
        self.measure = ConvergenceMeasure(st.relative_tolerance, st.absolute_tolerance)
        in_loop = {n: i for i, loop in enumerate(loops) for n in loop}
        self.units, seen = [], set()          # a name, or the names of one loop
        for n in order:
            i = in_loop.get(n)
            if i is None:
                self.units.append(n)
            elif i not in seen:
                seen.add(i)
                self.units.append([m for m in order if in_loop.get(m) == i])
        self.plans = {tuple(u): self._plan(u) for u in self.units if isinstance(u, list)}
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
                entries.append(self.ports.offsets[inst] + self.ports.readers[inst].index[var.vr])
            groups.append(slice(start, start + len(items)))
            start += len(items)
        accel = make_acceleration(self.settings.acceleration, self.settings.relaxation,
                                  int(self.settings.reuse), self.settings.filter)
        ports = self.ports
        # per member: its inputs, its step, its connected outputs (each sweep) and the rest (once)
        members = [(self.instances[n], ports.inputs.get(n), ports.coupling_readers.get(n), ports.rest.get(n))
                   for n in loop]
        return np.array(entries, dtype=np.intp), groups, accel, [], members

    def step(self, t, h):
        ports = self.ports
        for unit in self.units:
            if isinstance(unit, list):
                self._iterate(unit, t, h)
            else:
                ports.set_inputs(unit)
                self.instances[unit].do_step(t, h)
                ports.read(unit)

    def _iterate(self, loop: list[str], t: float, h: float) -> None:
        entries, groups, accel, past, members = self.plans[tuple(loop)]
        outputs = self.ports.outputs
        inst = [m[0] for m in members]
        saved = [i.get_state() for i in inst]
        x = self._predicted(outputs[entries], past)
        converged, worst, k = False, np.inf, 0
        try:
            for k in range(1, int(self.settings.max_iterations) + 1):
                if k > 1:
                    for i, s in zip(inst, saved):
                        i.set_state(s)
                outputs[entries] = x
                for i, inputs, reader, _ in members:
                    if inputs is not None:
                        write_inputs(inputs)
                    i.do_step(t, h)
                    if reader is not None:
                        reader.read()
                hx = outputs[entries]
                if k == 1:
                    accel.start_step(_group_scale(hx, groups))
                converged, worst = self.measure.check(hx - x, hx, groups)
                if converged:
                    break
                x = accel.next(x, hx)
        finally:
            for i, s in zip(inst, saved):
                i.free_state(s)
        for *_, rest in members if self.ports.recording else ():
            if rest is not None:
                rest.read()
        accel.end_step()
        past.append(hx)                      # the step's converged coupling data, for the next predictor
        del past[:-3]
        self.stats.add(k, worst, converged, t + h)
        self.last = (k, worst)
        if not converged and self.settings.on_divergence == "stop":
            raise CouplingDiverged(f"implicit coupling of {', '.join(loop)} did not converge in the step "
                                   f"to t = {t + h:.9g} s: relative residual {worst:.3g} after {k} iterations "
                                   f"(relative_tolerance {self.settings.relative_tolerance:g})")

    def _predicted(self, now: np.ndarray, past: list) -> np.ndarray:
        """The first iterate of the step: the coupling data extrapolated in time from the last
        steps' converged values (``now``, the last of them, and ``past``), by a polynomial of the
        predictor's degree. A better first guess saves quasi-Newton iterations; the converged
        solution is the same, to the tolerance."""
        degree = min(PREDICTORS.index(self.settings.predictor), len(past) - 1)   # constant, linear, quadratic
        if degree == 2:
            return 3.0 * now - 3.0 * past[-2] + past[-3]
        if degree == 1:
            return 2.0 * now - past[-2]
        return now

    def record(self) -> tuple:
        return self.last

    def summary(self) -> dict:
        st, s = self.settings, self.stats
        n = max(s.steps, 1)
        return {"acceleration": st.acceleration, "relaxation": st.relaxation,
                "max_iterations": st.max_iterations, "relative_tolerance": st.relative_tolerance,
                "absolute_tolerance": st.absolute_tolerance, "reuse": st.reuse,
                "iterations": {"mean": s.total / n, "max": s.max_iterations, "total": s.total},
                "residual": {"mean": s.residual_sum / n, "max": s.residual_max},
                "not_converged": {"count": s.not_converged_count, "first": s.not_converged}}

    def warnings(self) -> list[str]:
        s = self.stats
        if not s.not_converged_count:
            return []
        first = s.not_converged[0]
        return [f"implicit coupling did not converge in {s.not_converged_count} of {s.steps} steps (first at "
                f"t = {first['time']:.6g} s, relative residual {first['residual']:.3g}; tolerance "
                f"{self.settings.relative_tolerance:g}, max_iterations {self.settings.max_iterations}): "
                f"the results are not the implicit solution"]


def _group_scale(hx: np.ndarray, groups: list[slice]) -> np.ndarray:
    """Value preconditioning: each group divided by its size at the first sweep of the step."""
    scale = np.ones_like(hx)
    for g in groups:
        size = np.abs(hx[g]).max()
        scale[g] = 1.0 / size if size > 0 else 1.0
    return scale


SCHEMES = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi, "implicit": Implicit}


@dataclass(frozen=True)
class InputSource:
    """Where a run's results hold the value an input had in each step: the ``column`` of the
    output that fed it, ``lag`` rows before the row that ends the step (0: the source stepped
    first, its end-of-step value; 1: its value at the step's start). ``exact`` is False for a
    value fed back inside an implicit loop, which equals the recorded output only to the
    coupling's tolerance."""

    column: str
    lag: int
    exact: bool = True


def input_source(sc: Scenario, instance: str, variable: str) -> InputSource | None:
    """The ``InputSource`` of ``instance.variable`` under the scenario's scheme; None when no
    connection feeds it (it keeps its start value or the scenario's parameter)."""
    for c in sc.connections:
        if c.target != instance:
            continue
        for sv, dv in zip(c.source_vars, c.target_vars):
            if dv.name != variable:
                continue
            column = f"{c.source}.{sv.name}"
            if sc.scheme == "jacobi":
                return InputSource(column, 1)
            nodes = list(sc.fmus)
            edges = {(e.source, e.target) for e in sc.connections}
            if sc.scheme == "implicit" and any(
                    {c.source, instance} <= set(loop) for loop in strongly_connected_components(nodes, edges)):
                return InputSource(column, 0, exact=False)
            order = stepping_order(nodes, edges)
            return InputSource(column, 0 if order.index(c.source) < order.index(instance) else 1)
    return None
