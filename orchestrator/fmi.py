"""One FMI 2.0 co-simulation FMU loaded through fmpy's ``FMU2Slave``.

Variables are looked up by name, with FMI arrays (``Q[1]``, ``Q[2]``, ...) also reachable by
their base name (``Q``). The hot path (``RealTransfer``) calls the FMU's ``fmi2GetReal`` and
``fmi2SetReal`` with ctypes arrays built once, not per call: building them is most of fmpy's
per-call cost.
"""
from __future__ import annotations

import atexit
import copy
import ctypes
import re
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2String,
    fmi2ValueReference,
)

from .filecache import KNOWN, file_digest
from .outputs import OutputError

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
DISCARD = 2
TERMINATED, LAST_SUCCESSFUL_TIME = 3, 2       # fmi2StatusKind: fmi2Terminated, fmi2LastSuccessfulTime
PLATFORM = "linux64"      # the only platform whose FMU binaries flapfsi builds and tests
ARRAY_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]\Z")


class FmuError(RuntimeError):
    """An FMI call that failed, with the instance, the call, the time and the FMU's own log."""

    def __init__(self, instance: str, call: str, status: int | None, time: float | None, log: list[str]):
        """``status`` None: the call returned fmi2OK but the FMU logged an error."""
        self.instance, self.call, self.status, self.time, self.log = instance, call, status, time, log
        where = f" at t = {time:.9g} s" if time is not None else ""
        if status is None:
            outcome = "logged an error"
        else:
            label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
            outcome = f"returned fmi2{label.capitalize()}"
        reason = ("; ".join(log[-3:])) if log else "the FMU logged no reason"
        super().__init__(f"{instance}: {call}{where} {outcome}: {reason}")


class SimulationEnded(Exception):
    """An FMU ended the simulation (fmi2Terminated) inside a step, at ``time`` before its end:
    not a failure, but the other FMUs cannot be brought to that time."""

    def __init__(self, instance: str, time: float, log: list[str]):
        self.instance, self.time, self.log = instance, time, log
        super().__init__(f"{instance} ended the simulation at t = {time:.9g} s")


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: str           # Real, Integer, Boolean, String
    causality: str
    variability: str
    unit: str | None
    start: object
    min: float | None = None        # the model description's range, when it declares one
    max: float | None = None
    description: str = ""
    initial: str | None = None      # FMI 2's initial; None where the model description gives none
    items: tuple = ()               # an Enumeration's (name, value) items, from its declared type


def _bound(text):
    try:
        return float(text) if text not in (None, "") else None
    except (TypeError, ValueError):
        return None


def _items(v) -> tuple:
    """An Enumeration variable's items as (name, value) pairs (none for any other type)."""
    declared = getattr(v, "declaredType", None)
    if v.type != "Enumeration" or declared is None:
        return ()
    try:
        return tuple((i.name, int(i.value)) for i in declared.items)
    except (TypeError, ValueError):
        return ()


def describe_variables(model_description) -> tuple[dict[str, Variable], dict[str, list[Variable]]]:
    """Scalars by name, and FMI arrays by base name (elements in index order)."""
    scalars, arrays = {}, {}
    for v in model_description.modelVariables:
        var = Variable(v.name, v.valueReference, v.type, v.causality, v.variability,
                       getattr(v, "unit", None) or (v.declaredType.unit if v.declaredType else None),
                       v.start, _bound(getattr(v, "min", None)), _bound(getattr(v, "max", None)),
                       v.description or "", getattr(v, "initial", None), _items(v))
        scalars[v.name] = var
        m = ARRAY_ELEMENT.match(v.name)
        if m:
            arrays.setdefault(m["base"], []).append((int(m["index"]), var))
    arrays = {base: [v for _, v in sorted(els)] for base, els in arrays.items()
              if [i for i, _ in sorted(els)] == list(range(1, len(els) + 1))}
    return scalars, arrays


class LoadedFmu:
    """An FMU file opened (extracted, model description read) but not yet instantiated."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.model_description = read_model_description(str(self.path), validate=False)
        version = str(self.model_description.fmiVersion or "")
        if not version.startswith("2."):
            raise ValueError(f"{self.path.name} is an FMI {version or '(unknown version)'} FMU: flapfsi runs FMI 2.0 "
                             f"co-simulation FMUs only (FMI {version} is not supported)")
        if self.model_description.coSimulation is None:
            raise ValueError(f"{self.path}: not an FMI 2.0 co-simulation FMU")
        binary = f"binaries/{PLATFORM}/{self.model_description.coSimulation.modelIdentifier}.so"
        with zipfile.ZipFile(self.path) as z:
            names = z.namelist()
        if binary not in names:
            have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            raise ValueError(f"{self.path.name} has no binary for this platform ({binary}); "
                             f"it has {', '.join(have) or 'no binaries at all'}")
        self.scalars, self.arrays = describe_variables(self.model_description)

    def lookup(self, name: str) -> list[Variable] | None:
        """The scalar ``name``, or the elements of the array ``name``; None if neither."""
        if name in self.scalars:
            return [self.scalars[name]]
        return self.arrays.get(name)

    def names(self, causality: str | None = None) -> list[str]:
        """Variable names (arrays by base name) with the given causality, in declaration order."""
        out = []
        for v in self.model_description.modelVariables:
            if causality and v.causality != causality:
                continue
            m = ARRAY_ELEMENT.match(v.name)
            name = m["base"] if m and m["base"] in self.arrays else v.name
            if name not in out:
                out.append(name)
        return out


def load_fmu(path) -> LoadedFmu:
    """``LoadedFmu(path)``, its model description read once per file content: a sweep's cases
    each write the same FMUs into a folder of their own."""
    path = Path(path)
    loaded = KNOWN.of_content("FMU read", file_digest(path), lambda: LoadedFmu(path))
    if loaded.path != path:
        loaded = copy.copy(loaded)          # the same description, named by this file
        loaded.path = path
    return loaded


def unpacked(path: Path) -> str:
    """The folder an FMU is extracted into: one per distinct FMU file content and process,
    under a temporary folder the process removes when it exits (a sweep's worker: inside the
    sweep's work folder, which the sweep removes). A shared library once loaded stays mapped
    whatever dlclose says; extracting every instance anew mapped another copy of the FMU's
    binaries each time (0.84 MB a sweep case)."""
    digest = file_digest(path)

    def unpack() -> str:
        root = KNOWN.of_content("FMU folder", "root", _unpack_root, limit=None)
        folder = str(Path(root) / digest[:24])
        shutil.rmtree(folder, ignore_errors=True)
        try:
            return extract(str(path), unzipdir=folder)
        except OSError as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise OutputError(f"cannot unpack {Path(path).name} into {root}: {exc.strerror or exc} "
                              f"(the temporary folder; set TMPDIR to a folder with room)") from None
        except Exception as exc:  # noqa: BLE001 - fmpy's "Illegal path", a damaged zip: the FMU's fault
            shutil.rmtree(folder, ignore_errors=True)
            raise FmuError(f"{path}: cannot be unpacked: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                           ) from None
    # never forgotten while the process runs: its instances use the folder
    return KNOWN.of_content("FMU folder", digest, unpack, limit=None, valid=lambda folder: Path(folder).is_dir())


def _unpack_root() -> str:
    """The process's folder of unpacked FMUs, removed when it exits."""
    root = tempfile.mkdtemp(prefix="flapfsi_fmus_")
    atexit.register(shutil.rmtree, root, True)
    return root


def _dedupe_sys_path() -> None:
    """pythonfmu appends an FMU's resources to sys.path at every instantiation: keep each once."""
    seen = set()
    sys.path[:] = [p for p in sys.path if not (p in seen or seen.add(p))]


class FmuInstance:
    """An instantiated co-simulation slave; every failing call raises ``FmuError``."""

    def __init__(self, loaded: LoadedFmu, instance_name: str):
        self.loaded = loaded
        self.name = instance_name
        self.log: list[str] = []
        self.warnings: list[str] = []   # distinct fmi2Warning lines (the first 20)
        self.errors_logged = 0          # log lines with status fmi2Error or worse
        self.time: float | None = None
        self.ended_at: float | None = None    # where the FMU ended the simulation (fmi2Terminated)
        self.end_logged = False               # it logged in category terminateSimulation
        self.ending: list = []                # where it puts itself when it ends (a master's list, shared)
        self.error_at: float | None = None    # the step time of the last error logged
        md = loaded.model_description
        self.unzip_dir = unpacked(loaded.path)
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=instance_name)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._instantiated = False
        try:
            self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception as exc:  # fmpy raises a bare Exception when fmi2Instantiate returns NULL
            reason = "; ".join(self.log[-3:]) or str(exc)
            self.free()
            raise FmuError(instance_name, "fmi2Instantiate", 3, None, [reason]) from None
        finally:
            _dedupe_sys_path()
        self._instantiated = True
        dll = self.slave.dll
        self._doStep = dll.fmi2DoStep
        self._getReal = dll.fmi2GetReal
        self._setReal = dll.fmi2SetReal
        self.component = self.slave.component

    def _logger(self, env, instance, status, category, message):
        text = message.decode("utf-8", "replace") if message else ""
        if category == b"terminateSimulation":
            self.end_logged = True
        if len(self.log) >= 200:            # the recent lines are what a message needs
            del self.log[:100]
        self.log.append(text)
        if status >= 3:
            self.errors_logged += 1
            self.error_at = self.time
        elif status == 1 and text not in self.warnings and len(self.warnings) < 20:
            self.warnings.append(text)

    def check(self, call: str, status: int) -> None:
        if status > 1:
            raise FmuError(self.name, call, status, self.time, self.log)

    def call(self, call: str, fn, *args):
        """Run an fmpy call, turning its FMICallException, or an error it logged while returning
        fmi2OK (some FMUs have no other way to report one), into FmuError."""
        before = self.errors_logged
        try:
            result = fn(*args)
        except Exception as exc:  # fmpy's FMICallException carries the status
            status = getattr(exc, "status", 3)
            raise FmuError(self.name, call, status, self.time, self.log) from None
        if self.errors_logged > before:
            raise FmuError(self.name, call, None, self.time, self.log)
        return result

    def set_start(self, var: Variable, value) -> None:
        s = self.slave
        setter = {"Real": s.setReal, "Integer": s.setInteger, "Enumeration": s.setInteger, "Boolean": s.setBoolean,
                  "String": s.setString}[var.type]
        self.call(f"fmi2Set{var.type}({var.name})", setter, [var.vr], [value])

    def get_state(self):
        return self.call("fmi2GetFMUstate", self.slave.getFMUstate)

    def set_state(self, state) -> None:
        self.call("fmi2SetFMUstate", self.slave.setFMUstate, state)

    def free_state(self, state) -> None:
        self.call("fmi2FreeFMUstate", self.slave.freeFMUstate, state)

    def do_step(self, t: float, h: float) -> None:
        self.time = t
        status = self._doStep(self.component, t, h, 1)
        if status:
            if status == DISCARD and self._ended(t, h):
                return
            self.check("fmi2DoStep", status)
        elif self.end_logged:         # an FMU that ends the simulation by its log alone, stepping to the end
            self._end(t + h)

    def _end(self, when: float) -> None:
        self.ended_at = when
        self.ending.append(self)

    def _ended(self, t: float, h: float) -> bool:
        """After fmi2Discard: whether the FMU ended the simulation (fmi2GetBooleanStatus
        (fmi2Terminated), or a log line in category terminateSimulation where it cannot say so).
        Ended at the step's end: ``ended_at`` is set and the step counts as done; ended inside
        it: SimulationEnded."""
        if self.error_at == t:        # an error logged in this step: a failure (pythonfmu says terminated after any)
            return False
        dll, flag, when = self.slave.dll, fmi2Boolean(0), fmi2Real(t)
        asked = dll.fmi2GetBooleanStatus(self.component, TERMINATED, ctypes.byref(flag))
        if not ((asked == 0 and flag.value) or self.end_logged):
            return False
        if dll.fmi2GetRealStatus(self.component, LAST_SUCCESSFUL_TIME, ctypes.byref(when)) != 0:
            when.value = t
        if when.value < t + h:
            raise SimulationEnded(self.name, when.value, self.log)
        self._end(t + h)
        return True

    def reset(self) -> None:
        """fmi2Reset: the instance as fmi2Instantiate left it, its log forgotten."""
        self.call("fmi2Reset", self.slave.reset)
        self.log.clear()
        self.warnings.clear()
        self.errors_logged, self.time, self.ended_at, self.end_logged, self.ending = 0, None, None, False, []
        self.error_at = None

    def free(self) -> None:
        if getattr(self, "_instantiated", False):
            try:
                self.slave.terminate()
            except Exception:  # noqa: BLE001 - freeing must go on after a failed terminate
                pass
            try:
                self.slave.freeInstance()
            except Exception:  # noqa: BLE001
                pass
            self._instantiated = False


class InstancePool:
    """Instances kept for the next run of the same FMU under the same name, reset between runs.

    A sweep's worker runs thousands of cases; every fmi2Instantiate of a pythonfmu 0.7 FMU keeps
    about 1.3 kB that fmi2FreeInstance does not give back (measured: 3.9 kB a case for three FMUs),
    while fmi2Reset keeps nothing. ``acquire`` hands out a reset instance or a new one;
    ``release`` resets it for the next run, or frees it if the run failed or the reset does.
    """

    def __init__(self, max_idle: int = 16):
        self.max_idle = max_idle
        self._idle: dict[tuple[str, str], FmuInstance] = {}
        self.created = 0

    def acquire(self, loaded: LoadedFmu, instance_name: str) -> FmuInstance:
        key = (unpacked(loaded.path), instance_name)
        inst = self._idle.pop(key, None)
        if inst is not None and inst.loaded.model_description.guid == loaded.model_description.guid:
            inst.loaded = loaded
            return inst
        if inst is not None:
            inst.free()
        self.created += 1
        return FmuInstance(loaded, instance_name)

    def release(self, inst: FmuInstance, reusable: bool = True) -> None:
        key = (inst.unzip_dir, inst.name)
        if reusable and key not in self._idle and len(self._idle) < self.max_idle:
            try:
                inst.reset()
            except FmuError:
                inst.free()
                return
            self._idle[key] = inst
        else:
            inst.free()

    def close(self) -> None:
        """Free every idle instance."""
        while self._idle:
            self._idle.popitem()[1].free()


class RealPort:
    """A fixed set of Real variables of one instance, with a buffer built once.

    ``read`` fills ``values`` (a numpy view of the buffer) from the FMU; ``write`` sends it.
    ``share = (array, offset)`` places the buffer inside a larger ctypes array of fmi2Real (the
    master keeps every output it reads in one array, so a results row is one gather).
    """

    def __init__(self, instance: FmuInstance, vrs: list[int], share=None):
        n = len(vrs)
        self.instance, self.n = instance, n
        self.vr = (fmi2ValueReference * n)(*vrs)
        if share is None:
            self.buffer = (fmi2Real * n)()
        else:
            whole, offset = share
            self.buffer = (fmi2Real * n).from_buffer(whole, offset * ctypes.sizeof(fmi2Real))
        self.values = np.frombuffer(self.buffer, dtype=np.float64)   # a view, no copy
        self.index = {vr: i for i, vr in enumerate(vrs)}
        self._args = (instance.component, self.vr, ctypes.c_size_t(n), self.buffer)
        self._get, self._set = instance._getReal, instance._setReal

    def read(self) -> None:
        status = self._get(*self._args)
        if status:
            self.instance.check("fmi2GetReal", status)

    def write(self) -> None:
        status = self._set(*self._args)
        if status:
            self.instance.check("fmi2SetReal", status)


CTYPES = {"Integer": fmi2Integer, "Enumeration": fmi2Integer, "Boolean": fmi2Boolean, "String": fmi2String}
CALLS = {"Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean", "String": "String"}


class TypedPort:
    """Integer, Enumeration, Boolean or String variables of one instance, all of one type, with a
    buffer built once; ``values`` is a list of Python ints (Booleans 0 or 1) or strs. A String
    read is copied at once: the FMU's pointer is valid only until its next call."""

    def __init__(self, instance: FmuInstance, type_: str, vrs: list[int]):
        n = len(vrs)
        self.instance, self.type = instance, type_
        self.vr = (fmi2ValueReference * n)(*vrs)
        self.buffer = (CTYPES[type_] * n)()
        self.index = {vr: i for i, vr in enumerate(vrs)}
        self.values: list = [""] * n if type_ == "String" else [0] * n
        call = CALLS[type_]
        self._get_name, self._set_name = f"fmi2Get{call}", f"fmi2Set{call}"
        self._get, self._set = getattr(instance.slave.dll, self._get_name), getattr(instance.slave.dll, self._set_name)
        self._args = (instance.component, self.vr, ctypes.c_size_t(n), self.buffer)

    def read(self) -> None:
        status = self._get(*self._args)
        if status:
            self.instance.check(self._get_name, status)
        if self.type == "String":
            self.values = [b.decode("utf-8", "replace") if b is not None else "" for b in self.buffer]
        else:
            self.values = list(self.buffer)

    def write(self) -> None:
        if self.type == "String":
            for i, text in enumerate(self.values):
                self.buffer[i] = text.encode("utf-8")
        else:
            self.buffer[:] = self.values
        status = self._set(*self._args)
        if status:
            self.instance.check(self._set_name, status)


class InstanceReader:
    """The outputs a step reads of one instance: its Reals (a ``RealPort``, or None) and the
    ``TypedPort`` of each other type. Made only for an instance with a variable that is not Real:
    ``index`` and ``values`` are the Real port's, as a RealPort's are."""

    def __init__(self, real: RealPort | None, typed: list[TypedPort]):
        self.real, self.typed = real, list(typed)
        self.index = real.index if real is not None else {}
        self.values = real.values if real is not None else np.zeros(0)

    def read(self) -> None:
        if self.real is not None:
            self.real.read()
        for port in self.typed:
            port.read()

    def port_of(self, var: Variable) -> TypedPort:
        return next(p for p in self.typed if p.type == var.type and var.vr in p.index)
