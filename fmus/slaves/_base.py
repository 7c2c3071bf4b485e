"""What every flapfsi slave shares, by responsibility: its variables' declarations
(``_variables.Declarations``), their get and set (``_access.Access``), its FMU state
(``_saved.SavedState``), and here its lifecycle, resources and guards.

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

import numpy as np
from pythonfmu.enums import Fmi2Status
from pythonfmu.fmi2slave import Fmi2Slave

from ..wing import WingModel
from ._access import Access
from ._saved import SavedState
from ._variables import Declarations


class InThisProcess:
    """What the FMU's slaves keep for as long as the process that loaded the FMU: ``made``, what
    ``FlapFsiSlave.from_resource`` made of a resource file, by (file, size, mtime, what): pythonfmu's
    fmi2Reset makes the slave object anew, so no object of ours outlives a reset; and ``logged``,
    each distinct text logged, shared: pythonfmu 0.7's C++ side keeps a reference to every logged
    message's text and category (clearLogBuffer never releases what PyObject_GetAttr gave it), so
    each distinct string logged lives as long as the process, and the same text logged again
    through one shared object costs nothing (a sweep worker logging each case's lines stays flat)."""

    MAX_MADE, MAX_LOGGED = 64, 4096

    def __init__(self):
        self.made: dict[tuple, object] = {}
        self.logged: dict[str, str] = {}

    def shared(self, text: str) -> str:
        if len(self.logged) < self.MAX_LOGGED:
            return self.logged.setdefault(text, text)
        return self.logged.get(text, text)


# A module-level cache (one of three, docs/architecture.md): its lifetime is the FMU's process.
_IN_THIS_PROCESS = InThisProcess()


class FlapFsiSlave(Declarations, Access, SavedState, Fmi2Slave):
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
        memo = _IN_THIS_PROCESS.made
        made = memo.get(key)
        if made is None:
            if len(memo) >= InThisProcess.MAX_MADE:
                memo.clear()
            made = memo[key] = make()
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
        super().log(_IN_THIS_PROCESS.shared(str(msg)), status, _IN_THIS_PROCESS.shared(category))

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

