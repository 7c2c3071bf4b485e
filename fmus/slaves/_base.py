"""What every flapfsi slave shares: declared variables with units, vectors, and error reporting.

pythonfmu turns a Python exception in any callback into fmi2Fatal, loses its message and drops the
Python instance, after which the host's next call (even fmi2FreeInstance) crashes. No exception may
leave a callback: the reason is logged with fmi2Error instead. ``fmi2DoStep`` then fails cleanly
(pythonfmu reports a step returning False as fmi2Discard); a failed initialisation is logged when it
happens and fails every later step, since pythonfmu gives initialisation no status to return.
"""
from __future__ import annotations

import math
from pathlib import Path
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real, String

from ._state import INVALID, InvalidState, StateError, decode, encode

CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
             "output": Fmi2Causality.output}
VARIABILITY = {"fixed": Fmi2Variability.fixed, "tunable": Fmi2Variability.tunable,
               "continuous": Fmi2Variability.continuous}


class UnitReal(Real):
    """A Real with a ``unit`` attribute (pythonfmu's Real has none)."""

    def __init__(self, name, unit=None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


class FlapFsiSlave(Fmi2Slave):
    """Base class: subclasses declare variables in ``__init__`` and implement ``advance``.

    The FMU state (fmi2GetFMUstate and the serialize functions) is exactly what ``STATE`` lists
    (name -> kind, fmus/slaves/_state.py): the variables' attributes and hidden state such as the
    structure's integrator with its input samples; pythonfmu alone would save the registered
    variables only. Whatever initialisation derives from those (blade elements, spline
    coefficients) is rebuilt by ``restored`` after a state is set, never saved.
    """

    author = "flapfsi"
    license = "MIT"
    STATE = {"start_time": "f8", "failure": "str?", "initialized": "b1", "inputs_changed": "b1"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.start_time = 0.0
        self.failure: str | None = None   # why initialisation failed; every step then fails
        self.initialized = False          # set once initialize() succeeded
        self.parameters_changed = True    # set by every parameter setter; physics rebuilds on it
        self.inputs_changed = False       # set by every input setter; see refresh()
        self._units: list[str] = []
        self._real_get: dict = {}
        self._real_set: dict = {}

    # --- declarations --------------------------------------------------------------------
    def _declare(self, var, unit=None):
        if unit and unit not in self._units:
            self._units.append(unit)
        if var.causality in (Fmi2Causality.parameter, Fmi2Causality.input) and var.setter is not None:
            setter = var.setter
            flag = "parameters_changed" if var.causality == Fmi2Causality.parameter else "inputs_changed"

            def mark_and_set(v, setter=setter, flag=flag):
                setter(v)
                setattr(self, flag, True)
            var.setter = mark_and_set
        self.register_variable(var)
        if isinstance(var, Real):
            self._real_get[var.value_reference] = var.getter
            if var.setter is not None:
                self._real_set[var.value_reference] = var.setter

    def real(self, name, causality, variability, unit, description, attr=None, index=None):
        """Declare the Real ``name`` bound to ``self.<attr>`` (or ``self.<attr>[index]``)."""
        attr = attr or name
        if index is None:
            getter = lambda: float(getattr(self, attr))
            setter = lambda v: setattr(self, attr, float(v))
        else:
            getter = lambda: getattr(self, attr).item(index)
            setter = lambda v: getattr(self, attr).__setitem__(index, v)
        initial = Fmi2Initial.exact if causality in ("output", "parameter") else None
        if causality == "output":
            setter = None
        self._declare(UnitReal(name, unit=unit, causality=CAUSALITY[causality],
                               variability=VARIABILITY[variability], initial=initial,
                               description=description, getter=getter, setter=setter), unit)

    def vector(self, name, causality, variability, unit, description):
        """Declare ``name[1..len]`` as FMI array elements bound to the numpy array ``self.<name>``."""
        for i in range(len(getattr(self, name))):
            self.real(f"{name}[{i + 1}]", causality, variability, unit,
                      f"{description}, component {i + 1}", attr=name, index=i)

    def _parameter(self, kind, convert, name, variability, description):
        self._declare(kind(name, causality=Fmi2Causality.parameter, variability=VARIABILITY[variability],
                           initial=Fmi2Initial.exact, description=description,
                           getter=lambda: convert(getattr(self, name)),
                           setter=lambda v: setattr(self, name, convert(v))))

    def integer(self, name, variability, description):
        self._parameter(Integer, int, name, variability, description)

    def string(self, name, variability, description):
        self._parameter(String, str, name, variability, description)

    def boolean(self, name, variability, description):
        self._parameter(Boolean, bool, name, variability, description)

    def to_xml(self, model_options=dict()) -> Element:
        root = super().to_xml(model_options)
        if self._units:
            units = Element("UnitDefinitions")
            for u in self._units:
                units.append(Element("Unit", {"name": u}))
            root.insert(1, units)   # the schema wants it right after <CoSimulation>
        return root

    # pythonfmu's get_real/set_real check every variable's type on every call; these look the
    # accessor up directly (an unknown or non-Real reference still raises, as there).
    def refresh(self) -> None:
        """Bring outputs that depend directly on the inputs up to date (before fmi2GetReal)."""

    def get_real(self, vrs):
        get = self._real_get
        try:
            if self.inputs_changed:
                self.refresh()
                self.inputs_changed = False
            return [get[vr]() for vr in vrs]
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.log(f"{self.instance_name}: fmi2GetReal: {self._describe(exc, vrs)}", Fmi2Status.error)
            return [math.nan] * len(vrs)

    def set_real(self, vrs, values):
        put = self._real_set
        for vr, value in zip(vrs, values):
            try:
                put[vr](value)
            except Exception as exc:  # noqa: BLE001
                self.log(f"{self.instance_name}: fmi2SetReal: {self._describe(exc, [vr])}",
                         Fmi2Status.error)

    def _describe(self, exc, vrs) -> str:
        if isinstance(exc, KeyError):
            vr = exc.args[0]
            var = self.vars.get(vr)
            return (f"value reference {vr} is not a settable Real" if var is None
                    else f"{var.name} cannot be set or read here")
        return str(exc)

    def set_integer(self, vrs, values):
        self._guard("fmi2SetInteger", super().set_integer, vrs, values)

    def set_boolean(self, vrs, values):
        self._guard("fmi2SetBoolean", super().set_boolean, vrs, values)

    def set_string(self, vrs, values):
        self._guard("fmi2SetString", super().set_string, vrs, values)

    # --- FMU state ----------------------------------------------------------------------
    @classmethod
    def _model(cls) -> str:
        return f"{cls.__module__}.{cls.__qualname__}"

    def _state_values(self) -> dict:
        """The fields of ``STATE`` (dotted names reach into ``state_part``), arrays copied."""
        out = {}
        for name in self.STATE:
            value = self.state_part(name)
            out[name] = value.copy() if isinstance(value, np.ndarray) else value
        return out

    def state_part(self, name: str):
        """The value of state field ``name``; subclasses add their hidden fields."""
        return getattr(self, name)

    def restore_part(self, values: dict) -> None:
        """Set the fields of ``STATE``; subclasses handle their hidden fields first."""
        for name in self.STATE:
            if "." in name:
                continue
            current, value = getattr(self, name, None), values[name]
            if isinstance(current, np.ndarray):
                if value is None or value.shape != current.shape:
                    raise StateError(f"field {name!r}: shape {getattr(value, 'shape', None)}, "
                                     f"this FMU has {current.shape}")
                current[...] = value            # keep the array the FMI accessors are bound to
            else:
                setattr(self, name, value)

    def restored(self) -> None:
        """Rebuild what initialisation derives from the restored parameters."""
        self.parameters_changed = True

    def _get_fmu_state(self):
        try:
            return self._state_values()
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.log(f"{self.instance_name}: fmi2GetFMUstate: {exc}", Fmi2Status.error)
            return InvalidState(str(exc))

    def _set_fmu_state(self, state):
        if isinstance(state, InvalidState):
            self.log(f"{self.instance_name}: fmi2SetFMUstate: refused: {state.reason}", Fmi2Status.error)
            return
        saved = self._state_values()
        try:
            self.restore_part(state)
            self.restored()
        except Exception as exc:  # noqa: BLE001 - a bad state leaves the instance as it was
            self.restore_part(saved)
            self.restored()
            self.log(f"{self.instance_name}: fmi2SetFMUstate: refused: {exc}", Fmi2Status.error)

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        if isinstance(state, InvalidState):
            return INVALID + state.reason.encode("utf-8", "replace")
        try:
            return encode(cls._model(), cls.STATE, state)
        except StateError as exc:
            return INVALID + str(exc).encode("utf-8", "replace")

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes):
        """Never raises (pythonfmu would turn it into fmi2Fatal): a bad blob becomes an
        InvalidState, which the launcher refuses with fmi2Error and the reason."""
        try:
            return decode(cls._model(), cls.STATE, data)
        except StateError as exc:
            return InvalidState(f"state blob refused: {exc}")
        except Exception as exc:  # noqa: BLE001
            return InvalidState(f"state blob refused: {type(exc).__name__}: {exc}")

    # --- resources -----------------------------------------------------------------------
    def resource(self, name: str) -> Path:
        return Path(self.resources) / name

    # --- FMI callbacks -------------------------------------------------------------------
    def _guard(self, what: str, fn, *args) -> bool:
        try:
            fn(*args)
            return True
        except Exception as exc:  # noqa: BLE001 - the host must get a message, not a crash
            self.log(f"{self.instance_name}: {what}: {exc}", Fmi2Status.error)
            return False

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)

    def exit_initialization_mode(self):
        self.failure = None
        self.initialized = False
        try:
            self.initialize()
            self.initialized = True
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.failure = str(exc)
            self.log(f"{self.instance_name}: initialization: {exc}", Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if self.failure is not None:
            self.log(f"{self.instance_name}: step at t={current_time:.9g} s refused, initialization "
                     f"failed: {self.failure}", Fmi2Status.error)
            return False
        return self._guard(f"step at t={current_time:.9g} s", self.advance, current_time, step_size)

    def terminate(self):
        self._guard("fmi2Terminate", lambda: None)

    def initialize(self) -> None:
        """Check the parameters and compute the outputs at the start time."""

    def advance(self, t: float, h: float) -> None:
        raise NotImplementedError


def require_finite(**values) -> None:
    """Raise naming the first non-finite value (scalars or numpy arrays)."""
    for name, value in values.items():
        if isinstance(value, np.ndarray):
            if not np.isfinite(value).all():
                i = int(np.argmax(~np.isfinite(value)))
                raise ValueError(f"{name}[{i + 1}] = {float(value[i])!r} is not finite")
        elif not math.isfinite(value):
            raise ValueError(f"{name} = {value!r} is not finite")


def require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


DEG = math.pi / 180.0
