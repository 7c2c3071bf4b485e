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
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Real,
    fmi2ValueReference,
)

from .filecache import MAX_ENTRIES, file_digest
from .outputs import OutputError

STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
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


_LOADED: dict[str, LoadedFmu] = {}     # FMU content digest -> what reading it gave
_UNPACKED: dict[str, str] = {}         # FMU content digest -> its folder, once per process
_ROOT: list[str] = []


def load_fmu(path) -> LoadedFmu:
    """``LoadedFmu(path)``, its model description read once per file content: a sweep's cases
    each write the same FMUs into a folder of their own."""
    path = Path(path)
    digest = file_digest(path)
    loaded = _LOADED.get(digest)
    if loaded is None:
        if len(_LOADED) >= MAX_ENTRIES:
            _LOADED.clear()
        loaded = _LOADED[digest] = LoadedFmu(path)
    elif loaded.path != path:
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
    folder = _UNPACKED.get(digest)
    if folder is None or not Path(folder).is_dir():
        if not _ROOT:
            _ROOT.append(tempfile.mkdtemp(prefix="flapfsi_fmus_"))
            atexit.register(shutil.rmtree, _ROOT[0], True)
        folder = str(Path(_ROOT[0]) / digest[:24])
        shutil.rmtree(folder, ignore_errors=True)
        try:
            _UNPACKED[digest] = extract(str(path), unzipdir=folder)
        except OSError as exc:
            shutil.rmtree(folder, ignore_errors=True)
            raise OutputError(f"cannot unpack {Path(path).name} into {_ROOT[0]}: {exc.strerror or exc} "
                              f"(the temporary folder; set TMPDIR to a folder with room)") from None
        except Exception as exc:  # noqa: BLE001 - fmpy's "Illegal path", a damaged zip: the FMU's fault
            shutil.rmtree(folder, ignore_errors=True)
            raise FmuError(f"{path}: cannot be unpacked: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                           ) from None
    return _UNPACKED[digest]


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
        if len(self.log) >= 200:            # the recent lines are what a message needs
            del self.log[:100]
        self.log.append(text)
        if status >= 3:
            self.errors_logged += 1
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
            self.check("fmi2DoStep", status)

    def reset(self) -> None:
        """fmi2Reset: the instance as fmi2Instantiate left it, its log forgotten."""
        self.call("fmi2Reset", self.slave.reset)
        self.log.clear()
        self.warnings.clear()
        self.errors_logged, self.time = 0, None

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
