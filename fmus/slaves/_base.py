"""What every flapfsi slave shares: declared variables with units, vectors, and error reporting.

pythonfmu turns a Python exception in any callback into fmi2Fatal, loses its message and drops the
Python instance, after which the host's next call (even fmi2FreeInstance) crashes. No exception may
leave a callback: the reason is logged with fmi2Error instead. ``fmi2DoStep`` then fails cleanly
(pythonfmu reports a step returning False as fmi2Discard); a failed initialisation is logged when it
happens and fails every later step, since pythonfmu gives initialisation no status to return.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real, String

from ..wing import WingModel
from ._state import INVALID, InvalidState, OwnState, StateError, check_values, decode, encode

_MADE: dict[tuple, object] = {}     # FlapFsiSlave.from_resource: (file, size, mtime, what) -> made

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


# pythonfmu 0.7's C++ side keeps a reference to every logged message's text and category
# (clearLogBuffer never releases what PyObject_GetAttr gave it): each distinct string logged lives
# as long as the process. The same text logged again through one shared object costs nothing,
# so a sweep worker logging each case's lines stays flat.
_LOGGED: dict[str, str] = {}
MAX_LOGGED = 4096


def _shared(text: str) -> str:
    if len(_LOGGED) < MAX_LOGGED:
        return _LOGGED.setdefault(text, text)
    return _LOGGED.get(text, text)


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
    STATE = {"start_time": "f8", "failure": "str?", "initialized": "b1", "stepping": "b1", "inputs_changed": "b1"}
    STATE_LIMITS: dict = {}      # name -> (lo, hi) of hidden state fields; declared parameters add their ranges
    # Output -> the inputs it follows at once (direct feedthrough), by base name; the builder writes
    # them as the model description's ModelStructure dependencies. An output not listed follows
    # no input until the next step (FMI reads a missing list as "depends on every input").
    FEEDTHROUGH: dict[str, tuple[str, ...]] = {}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.start_time = 0.0
        self.failure: str | None = None   # why initialisation failed; every step then fails
        self.initialized = False          # set once initialize() succeeded
        self.parameters_changed = True    # set by every parameter setter; physics rebuilds on it
        self._parameter_edits = 0         # counts them (and restores): an own state of the same count has these parameters
        self._parameter_fields: set = set()
        self._dynamic_fields = None       # the STATE fields that are not parameters
        self.inputs_changed = False       # set by every input setter; see refresh()
        self.stepping = False             # after fmi2ExitInitializationMode: fixed parameters stay
        self._ranges_dirty = True
        self._units: list[str] = []
        self._real_get: dict = {}
        self._real_set: dict = {}
        self._outputs: list = []          # (name, getter) of every Real output
        self._output_attrs: dict = {}     # attribute -> is an array, of every Real output
        self._where: dict = {}            # Real value reference -> (attribute, index or None, is an input)
        self._get_plans: dict = {}        # tuple of value references -> segments (see _plan)
        self._set_plans: dict = {}
        self._ranges: list = []           # (name, getter, min, max, unit, why) of ranged parameters
        self._derived_vrs = frozenset()   # outputs worked out only when read (derive_outputs)
        self._derived_fresh = False
        self._wants_derived: dict = {}
        # In initialization mode the outputs follow the parameters and inputs set so far: they are
        # declared initial="exact" and pythonfmu writes no <InitialUnknowns>, so a master (libcosim,
        # Ecos) reads them there and starts its other FMUs from them.
        self._initializing = False
        self._init_current = False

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

    def real(self, name, causality, variability, unit, description, attr=None, index=None,
             min=None, max=None, why=None):
        """Declare the Real ``name`` bound to ``self.<attr>`` (or ``self.<attr>[index]``), with its
        physical range ``min``..``max`` (and ``why``, said when a value is refused)."""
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
            self._output_attrs[attr] = index is not None
        self._declare(UnitReal(name, unit=unit, min=min, max=max, causality=CAUSALITY[causality],
                               variability=VARIABILITY[variability], initial=initial,
                               description=description, getter=getter, setter=setter), unit, why)
        self._where[len(self.vars) - 1] = (attr, index, causality == "input")   # the reference just given

    def vector(self, name, causality, variability, unit, description, min=None, max=None, why=None):
        """Declare ``name[1..len]`` as FMI array elements bound to the numpy array ``self.<name>``."""
        for i in range(len(getattr(self, name))):
            self.real(f"{name}[{i + 1}]", causality, variability, unit,
                      f"{description}, component {i + 1}", attr=name, index=i, min=min, max=max, why=why)

    def _parameter(self, kind, convert, name, variability, description, **ranged):
        why = ranged.pop("why", None)
        self._declare(kind(name, causality=Fmi2Causality.parameter, variability=VARIABILITY[variability],
                           initial=Fmi2Initial.exact, description=description,
                           getter=lambda: convert(getattr(self, name)),
                           setter=lambda v: setattr(self, name, convert(v)), **ranged), why=why)

    def integer(self, name, variability, description, min=None, max=None, why=None):
        self._parameter(RangedInteger, int, name, variability, description, min=min, max=max, why=why)

    def string(self, name, variability, description):
        self._parameter(String, str, name, variability, description)

    def boolean(self, name, variability, description):
        self._parameter(Boolean, bool, name, variability, description)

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

    # pythonfmu's get_real/set_real check every variable's type on every call; these look the
    # accessor up directly (an unknown or non-Real reference still raises, as there).
    def refresh(self) -> None:
        """Bring outputs that depend directly on the inputs up to date (before fmi2GetReal)."""

    def _plan(self, vrs, inputs_only: bool):
        """The value references ``vrs`` as runs of one attribute: ``(attribute, start, stop,
        first, last)`` says ``values[first:last]`` are ``self.<attribute>[start:stop]`` (``start``
        None: a scalar). None if a reference is not a Real (or, with ``inputs_only``, not an input)."""
        segments = []
        for j, vr in enumerate(vrs):
            where = self._where.get(vr)
            if where is None or (inputs_only and not where[2]):
                return None
            attr, index, _ = where
            last = segments[-1] if segments else None
            if (index is not None and last is not None and last[0] == attr and last[1] is not None
                    and last[2] == index):
                segments[-1] = (attr, last[1], index + 1, last[3], j + 1)
            else:
                segments.append((attr, index, None if index is None else index + 1, j, j + 1))
        return segments

    def derive_outputs(self, attrs: tuple[str, ...], compute) -> None:
        """The outputs bound to ``attrs`` are worked out by ``compute()`` only when a master reads
        one of them (a run that does not record them pays nothing); ``outputs_changed()`` after
        every evaluation makes them stale."""
        self._derived_vrs = frozenset(vr for vr, (attr, _, _) in self._where.items() if attr in attrs)
        self._derived_compute = compute

    def outputs_changed(self) -> None:
        self._derived_fresh = False

    def _initial_outputs(self) -> None:
        """The outputs at the start time from what is set so far (initialization mode only). A
        combination that does not initialise yet (parameters still being set) leaves them as they
        were: fmi2ExitInitializationMode says what is wrong."""
        self._init_current = True
        try:
            self.check_ranges()
            self.initialize()
            self.initialized = True
            self._derived_fresh = False
        except Exception:  # noqa: BLE001 - see the docstring
            self.initialized = False

    def get_real(self, vrs):
        # Runs of array elements are read with one tolist() each (a master reads the same
        # references every step, so the plan is made once).
        try:
            if self._initializing and not self._init_current:
                self._initial_outputs()
            if self.inputs_changed:        # first: the derived outputs follow what refresh() worked out
                self.refresh()
                self.inputs_changed = False
            key = tuple(vrs)
            if not self._derived_fresh and self._derived_vrs:
                wants = self._wants_derived.get(key)
                if wants is None:
                    wants = self._wants_derived[key] = not self._derived_vrs.isdisjoint(key)
                if wants and self.initialized:
                    self._guard("fmi2GetReal", self._derived_compute)
                    self._derived_fresh = True
            plan = self._get_plans.get(key)
            if plan is None:
                plan = self._plan(key, inputs_only=False)
                if plan is None:            # an unknown reference: the message names it
                    get = self._real_get
                    return [get[vr]() for vr in vrs]
                self._get_plans[key] = plan
            out = []
            for attr, start, stop, _, _ in plan:
                value = getattr(self, attr)
                if start is None:
                    out.append(float(value))
                else:
                    out += value[start:stop].tolist()
            return out
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.log(f"{self.instance_name}: fmi2GetReal: {self._describe(exc, vrs)}", Fmi2Status.error)
            return [math.nan] * len(vrs)

    def _get_typed(self, what: str, getter, vrs, default):
        """pythonfmu's typed getters raise on an unknown or mistyped reference (fmi2Fatal): log it
        (the launcher then returns fmi2Error) and give the host default values."""
        if self._initializing and not self._init_current:
            self._initial_outputs()
        try:
            return getter(vrs)
        except Exception as exc:  # noqa: BLE001 - the host must get a message, not a crash
            self.log(f"{self.instance_name}: {what}: {self._describe(exc, vrs)}", Fmi2Status.error)
            return [default] * len(vrs)

    def get_integer(self, vrs):
        return self._get_typed("fmi2GetInteger", super().get_integer, vrs, 0)

    def get_boolean(self, vrs):
        return self._get_typed("fmi2GetBoolean", super().get_boolean, vrs, False)

    def get_string(self, vrs):
        return self._get_typed("fmi2GetString", super().get_string, vrs, "")

    def set_real(self, vrs, values):
        key = tuple(vrs)
        plan = self._set_plans.get(key)
        if plan is None and key not in self._set_plans:
            plan = self._set_plans[key] = self._plan(key, inputs_only=True)
        if plan is not None:                # inputs only: one slice assignment per run
            try:
                for attr, start, stop, first, last in plan:
                    if start is None:
                        setattr(self, attr, float(values[first]))
                    else:
                        getattr(self, attr)[start:stop] = values[first:last]
                self.inputs_changed = True
                self._init_current = False
                return
            except Exception:  # noqa: BLE001 - the per-variable path below names the culprit
                pass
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
            return (f"value reference {vr} names no variable of this FMU" if var is None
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
        ndarray = np.ndarray
        for name in self.STATE:
            value = self.state_part(name) if "." in name else getattr(self, name)
            out[name] = value.copy() if type(value) is ndarray else value
        return out

    def state_part(self, name: str):
        """The value of state field ``name``; subclasses add their hidden fields."""
        return getattr(self, name)

    def restore_part(self, values: dict, trusted: bool = False) -> None:
        """Set the fields of ``STATE``; subclasses handle their hidden fields first. ``trusted``:
        a state this instance saved, its parameters unchanged since: they are not set again, and
        no field's shape is checked (here or in subclasses' hidden fields)."""
        if trusted:
            if self._dynamic_fields is None:
                self._dynamic_fields = tuple(n for n in self.STATE if "." not in n and n not in self._parameter_fields)
            ndarray = np.ndarray
            for name in self._dynamic_fields:     # saved by this instance as it is: the shapes fit
                current = getattr(self, name, None)
                if type(current) is ndarray:
                    current[...] = values[name]
                else:
                    setattr(self, name, values[name])
            return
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
        self._parameter_edits += 1
        self.rewound()

    def rewound(self) -> None:
        """After a trusted restore (the parameters as they were): only what follows the state."""
        self._derived_fresh = False

    def _get_fmu_state(self):
        try:
            return OwnState(self, self._state_values(), self._parameter_edits)
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.log(f"{self.instance_name}: fmi2GetFMUstate: {exc}", Fmi2Status.error)
            return InvalidState(str(exc))

    def _set_fmu_state(self, state):
        if isinstance(state, InvalidState):
            self.log(f"{self.instance_name}: fmi2SetFMUstate: refused: {state.reason}", Fmi2Status.error)
            return
        # A state this instance saved fits it (an implicit master restores one every iteration);
        # one read from a blob may not, so the instance is kept to go back to. Saved with the
        # parameters it has now, only the state moves: nothing derived from them is rebuilt.
        own = type(state) is OwnState and state.owner is self
        trusted = own and state.edits == self._parameter_edits
        saved = None if own else self._state_values()
        try:
            self.restore_part(state, trusted)
            if trusted:
                self.rewound()
            else:
                self.restored()
        except Exception as exc:  # noqa: BLE001 - a bad state leaves the instance as it was
            if saved is None:
                self.failure = f"fmi2SetFMUstate of its own saved state failed: {exc}"
            else:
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
            values = decode(cls._model(), cls.STATE, data)
            check_values(values, {**cls.__dict__.get("_declared_limits", {}), **cls.STATE_LIMITS})
            return values
        except StateError as exc:
            return InvalidState(f"state blob refused: {exc}")
        except Exception as exc:  # noqa: BLE001
            return InvalidState(f"state blob refused: {type(exc).__name__}: {exc}")

    # --- resources -----------------------------------------------------------------------
    def resource(self, name: str) -> Path:
        return Path(self.resources) / name

    def carried_wing(self) -> WingModel:
        """The wing the FMU carries (resources/wing.npz), read once per process (``from_resource``)."""
        return self.from_resource("wing.npz", ("wing",), lambda: WingModel.load(self.resource("wing.npz")))

    def from_resource(self, name: str, what: tuple, make):
        """``make()``, what the slave makes of resource ``name`` (``what`` names it: the wing
        read, its blade elements for n strips), once per process while the file is unchanged.
        pythonfmu's fmi2Reset makes the slave object anew, and each case of a sweep is a reset:
        reading the wing and its thin-plate spline again cost a case 20 ms. What is made is shared
        between instances, so nothing may change it."""
        path = self.resource(name)
        stat = path.stat()
        key = (str(path), stat.st_size, stat.st_mtime_ns, what)
        made = _MADE.get(key)
        if made is None:
            if len(_MADE) >= 64:
                _MADE.clear()
            made = _MADE[key] = make()
        return made

    # --- FMI callbacks -------------------------------------------------------------------
    def _guard(self, what: str, fn, *args) -> bool:
        try:
            fn(*args)
            return True
        except Exception as exc:  # noqa: BLE001 - the host must get a message, not a crash
            self.log(f"{self.instance_name}: {what}: {exc}", Fmi2Status.error)
            return False

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None):
        if category is None:
            category = f"logStatus{status.name.capitalize()}"
            if category not in self.log_categories:
                category = "logAll"
        super().log(_shared(str(msg)), status, _shared(category))

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.start_time = float(start_time)
        # Which Python and numpy the host got us (a C host's FMU starts the runtime it was built
        # with). Said here, the first call after fmi2Instantiate: pythonfmu cannot log from there.
        self.log(f"{self.instance_name}: Python {sys.version.split()[0]} ({sys.prefix}), numpy {np.__version__} "
                 f"({Path(np.__file__).parent})", Fmi2Status.ok)

    def enter_initialization_mode(self):
        self._initializing, self._init_current = True, False

    def exit_initialization_mode(self):
        self._initializing = False
        self.failure = None
        self.initialized = False
        self.stepping = True
        try:
            self.check_ranges()
            self.initialize()
            self.check_outputs()
            self.initialized = True
        except Exception as exc:  # noqa: BLE001 - see the module docstring
            self.failure = str(exc)
            self.log(f"{self.instance_name}: initialization: {exc}", Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if not self.stepping:
            self.log(f"{self.instance_name}: fmi2DoStep before the FMU was initialised "
                     f"(call fmi2EnterInitializationMode and fmi2ExitInitializationMode first)", Fmi2Status.error)
            return False
        if self.failure is not None:
            self.log(f"{self.instance_name}: step at t={current_time:.9g} s refused, initialization "
                     f"failed: {self.failure}", Fmi2Status.error)
            return False
        if not (math.isfinite(step_size) and step_size > 0 and math.isfinite(current_time)):
            self.log(f"{self.instance_name}: fmi2DoStep(t = {current_time!r} s, h = {step_size!r} s) refused: "
                     f"the time must be finite and the step a positive finite number", Fmi2Status.error)
            return False
        try:
            if self._ranges_dirty:
                self.check_ranges()
            self.advance(current_time, step_size)
            self.check_outputs()
            return True
        except Exception as exc:  # noqa: BLE001 - the host must get a message, not a crash
            self.log(f"{self.instance_name}: step at t={current_time:.9g} s: {exc}", Fmi2Status.error)
            return False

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


def all_finite(x: np.ndarray) -> bool:
    """Whether every value of ``x`` is finite, from one sum in Python floats (no numpy warning;
    an overflow of the sum alone is settled value by value)."""
    return math.isfinite(sum(x.tolist())) or bool(np.isfinite(x).all())


def require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)

