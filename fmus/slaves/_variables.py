"""The variables a flapfsi slave declares: units, ranges and the model description they make."""
from __future__ import annotations

import math
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
             "output": Fmi2Causality.output}
VARIABILITY = {"fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable,
               "continuous": Fmi2Variability.continuous}


class UnitReal(Real):
    """A Real with ``unit`` and the physical range ``min``..``max`` (pythonfmu's Real has neither)."""

    def __init__(self, name, unit=None, min=None, max=None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit, self.min, self.max = unit, min, max

    def to_xml(self):
        node = super().to_xml()
        real = node.find("Real")
        if self.unit:
            real.set("unit", self.unit)
        for key in ("min", "max"):
            if getattr(self, key) is not None:
                real.set(key, f"{getattr(self, key):.16g}")
        return node


class RangedInteger(Integer):
    """An Integer with the range ``min``..``max`` in the model description."""

    def __init__(self, name, min=None, max=None, **kwargs):
        super().__init__(name, **kwargs)
        self.min, self.max = min, max

    def to_xml(self):
        node = super().to_xml()
        for key in ("min", "max"):
            if getattr(self, key) is not None:
                node.find("Integer").set(key, str(getattr(self, key)))
        return node


def out_of_range(name: str, value, lo, hi, unit: str | None, why: str | None) -> str | None:
    """The refusal of a value outside ``[lo, hi]`` (or not finite), or None when it is fine."""
    if isinstance(value, float) and not math.isfinite(value):
        return f"{name} = {value!r} is not finite"
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        u = f" {unit}" if unit and unit != "1" else ""
        bounds = f"{lo:g} .. {hi:g}" if lo is not None and hi is not None else (
            f">= {lo:g}" if lo is not None else f"<= {hi:g}")
        return f"{name} = {value!r}{u}: outside {bounds}{u}" + (f" ({why})" if why else "")
    return None


class Declarations:
    """FlapFsiSlave's declarations: every variable with its causality, unit, physical range, start
    value and membership of the FMU state, in one declaration each (``real``, ``vector``,
    ``integer``, ``boolean``, ``string``)."""

    # --- declarations --------------------------------------------------------------------
    def _declare(self, var, unit=None, why=None):
        if unit and unit not in self._units:
            self._units.append(unit)
        if var.causality in (Fmi2Causality.parameter, Fmi2Causality.input) and var.setter is not None:
            setter = var.setter
            flag = "parameters_changed" if var.causality == Fmi2Causality.parameter else "inputs_changed"
            if flag == "parameters_changed":
                self._parameter_fields.add(var.name.split("[")[0])
            fixed = var.variability == Fmi2Variability.fixed and var.causality == Fmi2Causality.parameter

            def mark_and_set(v, setter=setter, flag=flag, fixed=fixed, name=var.name):
                if fixed and self.stepping:
                    raise ValueError(f"{name} is a fixed parameter: it can only be set before "
                                     f"fmi2ExitInitializationMode (fmi2Reset the FMU to change it)")
                setter(v)
                setattr(self, flag, True)
                self._init_current = False
                if flag == "parameters_changed":
                    self._ranges_dirty = True
                    self._parameter_edits += 1
            var.setter = mark_and_set
        self.register_variable(var)
        if isinstance(var, Real):
            self._real_get[var.value_reference] = var.getter
            if var.setter is not None:
                self._real_set[var.value_reference] = var.setter
        if var.causality == Fmi2Causality.output and isinstance(var, Real):
            self._outputs.append((var.name, var.getter))
        if var.causality == Fmi2Causality.parameter and (getattr(var, "min", None) is not None
                                                         or getattr(var, "max", None) is not None):
            self._ranges.append((var.name, var.getter, var.min, var.max, unit, why))
            # the same range for the state field a restored state sets (an array's elements share it)
            limits = type(self).__dict__.get("_declared_limits")
            if limits is None:
                limits = {}
                type(self)._declared_limits = limits
            lo, hi = (-math.inf if var.min is None else var.min), (math.inf if var.max is None else var.max)
            limits[var.name.split("[")[0]] = (lo, hi)

    def _in_state(self, attr: str, kind: str) -> None:
        """``self.<attr>`` is a field of the FMU state (fmus/slaves/_state.py kinds), for the class."""
        declared = type(self).__dict__.get("_declared_state")
        if declared is None:
            declared = {}
            type(self)._declared_state = declared
        declared.setdefault(attr, kind)

    def real(self, name, causality, variability, unit, description, attr=None, index=None,
             min=None, max=None, why=None, start=None, state=True):
        """Declare the Real ``name`` bound to ``self.<attr>`` (or ``self.<attr>[index]``), with its
        physical range ``min``..``max`` (and ``why``, said when a value is refused), its start value
        ``start`` (the attribute set to it) and, ``state``, as a field of the FMU state."""
        attr = attr or name
        if index is None:
            if start is not None:
                setattr(self, attr, float(start))
            if state:
                self._in_state(attr, "f8")
        if index is None:
            getter = lambda: float(getattr(self, attr))
            setter = lambda v: setattr(self, attr, float(v))
        else:
            getter = lambda: getattr(self, attr).item(index)
            setter = lambda v: getattr(self, attr).__setitem__(index, v)
        initial = Fmi2Initial.exact if causality in ("output", "parameter") else None
        if causality == "output":
            setter = None
            self._output_attrs[attr] = index is not None
        self._declare(UnitReal(name, unit=unit, min=min, max=max, causality=CAUSALITY[causality],
                               variability=VARIABILITY[variability], initial=initial,
                               description=description, getter=getter, setter=setter), unit, why)
        self._where[len(self.vars) - 1] = (attr, index, causality == "input")   # the reference just given

    def vector(self, name, causality, variability, unit, description, min=None, max=None, why=None,
               start=None, state=True):
        """Declare ``name[1..len]`` as FMI array elements bound to the numpy array ``self.<name>``:
        ``start`` (an array, kept as it is: it may be a view of a row the slave fills at once; or
        values, copied), else the attribute as it is; ``state``: the array is a field of the FMU state."""
        if start is not None:
            setattr(self, name, start if isinstance(start, np.ndarray) else np.array(start, dtype=float))
        for i in range(len(getattr(self, name))):
            self.real(f"{name}[{i + 1}]", causality, variability, unit,
                      f"{description}, component {i + 1}", attr=name, index=i, min=min, max=max, why=why)
        if state:
            self._in_state(name, "f8[]")

    def _parameter(self, kind, convert, name, variability, description, start=None, state=True, **ranged):
        why = ranged.pop("why", None)
        if start is not None:
            setattr(self, name, convert(start))
        if state:
            self._in_state(name, {Integer: "i8", RangedInteger: "i8", String: "str", Boolean: "b1"}[kind])
        self._declare(kind(name, causality=Fmi2Causality.parameter, variability=VARIABILITY[variability],
                           initial=Fmi2Initial.exact, description=description,
                           getter=lambda: convert(getattr(self, name)),
                           setter=lambda v: setattr(self, name, convert(v)), **ranged), why=why)

    def integer(self, name, variability, description, min=None, max=None, why=None, start=None, state=True):
        self._parameter(RangedInteger, int, name, variability, description, start, state, min=min, max=max, why=why)

    def string(self, name, variability, description, start=None, state=True):
        self._parameter(String, str, name, variability, description, start, state)

    def boolean(self, name, variability, description, start=None, state=True):
        self._parameter(Boolean, bool, name, variability, description, start, state)

    def check_ranges(self) -> None:
        """Raise naming the first parameter outside its declared range."""
        self._ranges_dirty = False
        for name, getter, lo, hi, unit, why in self._ranges:
            problem = out_of_range(name, getter(), lo, hi, unit, why)
            if problem:
                raise ValueError(problem)

    def check_outputs(self) -> None:
        """Raise naming the first output that is not finite (an overflow from absurd inputs).
        One sum per output array first: it is finite when every value is (an overflow of the sum
        alone falls through to the value-by-value check, which then finds nothing)."""
        total = 0.0
        for attr, is_array in self._output_attrs.items():
            value = getattr(self, attr)
            total += sum(value.tolist()) if is_array else value
        if math.isfinite(total):
            return
        for name, getter in self._outputs:
            value = getter()
            if not math.isfinite(value):
                raise ValueError(f"output {name} = {value!r} is not finite; the inputs "
                                 f"{self.describe_inputs()} are outside what this FMU can compute")

    def describe_inputs(self) -> str:
        values = [f"{v.name} = {v.getter():.6g}" for v in self.vars.values()
                  if v.causality == Fmi2Causality.input and isinstance(v, Real)]
        return ", ".join(values[:8]) + (", ..." if len(values) > 8 else "") if values else "(none)"

    def to_xml(self, model_options=None) -> Element:
        root = super().to_xml(model_options if model_options is not None else {})
        if self._units:
            units = Element("UnitDefinitions")
            for u in self._units:
                units.append(Element("Unit", {"name": u}))
            root.insert(1, units)   # the schema wants it right after <CoSimulation>
        return root
