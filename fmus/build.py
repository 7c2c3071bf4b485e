"""Pack the slaves into FMI 2.0 co-simulation ``.fmu`` files with pythonfmu.

pythonfmu imports an FMU's modules by name, process-wide, so two FMUs that ship a module of the
same name would silently share the first one's code (and look up submodules in the first one's
folder, which may be gone). Each FMU therefore ships this package's physics and slave modules as
its own package ``flapfsi_<role>_<digest>_lib``, with an entry script ``flapfsi_<role>_<digest>.py``;
the digest is that of the shipped source, so no two FMUs share a module name unless they are the
same FMU built from the same source.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib
import importlib.util
import json
import os
import py_compile
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .aero_registry import AERO_MODELS
from .wing import WingModel

PACKAGE_DIR = Path(__file__).parent
# Every module of this package goes into the FMUs except this builder: the package is what the
# FMUs ship (numpy and the standard library only); wing pre-processing and studies live in the
# application package on top.
NOT_SHIPPED = ("build.py",)
SHIM_SOURCE = PACKAGE_DIR / "native" / "flapfsi_shim.c"


# pythonfmu 0.7's loader re-runs the entry script in its module's namespace on every
# fmi2Instantiate and then releases a reference to that namespace it never took (a borrowed
# PyModule_GetDict result), so the second instance, or interpreter exit, touches freed memory.
# The script therefore takes one reference to its own namespace each time it runs.
# In a C or C++ host the FMU's launcher (fmus/native/flapfsi_shim.c) starts Python itself and sets
# FLAPFSI_EMBEDDED_PYTHON; that interpreter sees its base installation only, so the script puts
# $FLAPFSI_PYTHONPATH (the launcher's choice: the recorded environment where it exists, a virtual
# environment on PATH) or else the environment recorded at build time first on sys.path, for numpy.
ENTRY_SCRIPT = '''"""Entry point of the {model} FMU (flapfsi); pythonfmu imports it by name."""
import os
import sys

sys.__dict__.setdefault("_flapfsi_namespaces", []).append(globals())  # see fmus/build.py

if os.environ.get("FLAPFSI_EMBEDDED_PYTHON"):
    _paths = os.environ.get("FLAPFSI_PYTHONPATH", "")
    if not _paths:
        with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "flapfsi_runtime.txt")) as _f:
            _paths = dict(line.rstrip("\\n").split("=", 1) for line in _f if "=" in line).get("pythonpath", "")
    # ahead of the base installation's site-packages, as in a virtual environment
    for _i, _p in enumerate(p for p in _paths.split(os.pathsep) if p):
        if _p in sys.path:
            sys.path.remove(_p)
        sys.path.insert(1 + _i, _p)

try:
    import numpy  # noqa: F401 - the FMUs' one dependency, said plainly where it is missing
except ImportError:
    raise ImportError(
        f"the {model} FMU needs numpy, which the Python it runs in lacks: Python "
        f"{{sys.version.split()[0]}} of {{sys.prefix}}, numpy looked for in {{os.pathsep.join(sys.path)}}. "
        "Give it an environment with numpy: FLAPFSI_PYTHONPATH=<its site-packages> (folders separated "
        "by ':'), or a virtual environment with numpy whose bin folder is first on PATH (docs/fmus.md)"
    ) from None

from {package}.slaves.{module} import {base}  # noqa: E402,F401
{subclass}'''
# A registered aerodynamic model that the slave of its family serves: a subclass naming it.
MODEL_SUBCLASS = '''

class {model}({base}):
    MODEL = "{aero_model}"
    description = {description!r}
'''


@dataclass(frozen=True)
class FmuRole:
    module: str          # module under fmus.slaves
    model: str           # slave class = model identifier = file stem
    needs_wing: bool
    role: str            # what it is in the system: kinematics, aero or structure
    aero_model: str | None = None     # an aero FMU's model (fmus.aero_registry.AERO_MODELS), if it has one
    base: str | None = None           # the module's class it subclasses for its model (None: ``model`` itself)
    files: tuple = ()                 # (String parameter that names a file, the resource read when it is empty)

    def slave_class(self):
        """The slave class (the one the entry script defines, for a model's subclass)."""
        cls = getattr(importlib.import_module(f"{__package__}.slaves.{self.module}"), self.base or self.model)
        return cls if self.base is None else type(self.model, (cls,), {"MODEL": self.aero_model})

    def entry_script(self, package: str) -> str:
        subclass = "" if self.base is None else MODEL_SUBCLASS.format(
            model=self.model, base=self.base, aero_model=self.aero_model,
            description=AERO_MODELS[self.aero_model].description)
        return ENTRY_SCRIPT.format(model=self.model, package=package, module=self.module,
                                   base=self.base or self.model, subclass=subclass)


ROLES = {
    "kinematics": FmuRole("kinematics_driver", "KinematicsDriver", needs_wing=False, role="kinematics",
                          files=(("table", "kinematics.csv"),)),
    "bet": FmuRole("aero_load", "BetLoad", needs_wing=True, role="aero", aero_model="bet", base="AeroLoad"),
    "bet_spanwise": FmuRole("bet_spanwise", "BetLoadSpanwise", needs_wing=True, role="aero", aero_model="bet"),
    "structure": FmuRole("modal_structure", "ModalStructure", needs_wing=True, role="structure"),
}
# Every registered aerodynamic model: an FMU of the one aerodynamic slave, named after it.
ROLES.update({name: FmuRole("aero_load", model.model_identifier, needs_wing=True, role="aero", aero_model=name,
                            base="AeroLoad", files=tuple(model.files.items()))
              for name, model in AERO_MODELS.items() if name not in ROLES})


def role_of_model(model_name: str) -> FmuRole | None:
    """The role of the built-in FMU of this model name, None for any other."""
    return next((r for r in ROLES.values() if r.model == model_name), None)


def file_parameters(model_name: str) -> dict[str, str]:
    """A built-in FMU's String parameters that name files (by its model name) -> the resource it
    reads when one is empty; nothing for any other FMU."""
    role = role_of_model(model_name)
    return dict(role.files) if role is not None else {}


def shipped_sources() -> list[Path]:
    return sorted(p for p in PACKAGE_DIR.rglob("*.py")
                  if p.name not in NOT_SHIPPED and "__pycache__" not in p.parts)


def build_inputs(wing: Path) -> list[Path]:
    """The files a build depends on: the shipped source, the launcher's and the wing (a caller
    that checks built FMUs often keeps ``build_key`` while these are unchanged)."""
    return shipped_sources() + [SHIM_SOURCE, Path(wing)]


def source_digest() -> str:
    """The shipped source's digest (the launcher's source included)."""
    h = hashlib.sha256()
    for p in shipped_sources() + [SHIM_SOURCE]:
        h.update(p.relative_to(PACKAGE_DIR).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def build_key(wing: Path) -> str:
    """What a set of built FMUs depends on: the shipped source and the wing file's bytes (the
    default table shipped in the table FMU does not change what scenarios that name one get)."""
    return f"{source_digest()}-{file_digest(wing)}"


def _stage_package(stage: Path, package: str) -> Path:
    dest = stage / package
    for src in shipped_sources():
        target = dest / src.relative_to(PACKAGE_DIR)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    return dest


def runtime_settings() -> str:
    """resources/flapfsi_runtime.txt: the Python runtime and environment of this build."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    libpython = Path(libdir) / soname if libdir and soname else Path("")
    paths = [p for p in dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])]
    return (f"libpython={libpython if libpython.is_file() else ''}\n"
            f"pythonhome={sys.base_prefix}\n"
            f"pythonpath={os.pathsep.join(paths)}\n"
            f"python_version={sys.version.split()[0]}\n")


def compile_shim(out: Path) -> Path | None:
    """The launcher library (C, built with the system compiler); None if there is no compiler."""
    import fmpy
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    headers = Path(fmpy.__file__).parent / "c-code"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-pthread", f"-I{headers}", "-o", str(out), str(SHIM_SOURCE), "-ldl"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"compiling {SHIM_SOURCE.name} failed:\n{done.stderr}")
    return out


def model_structure(description: bytes, feedthrough: dict[str, tuple[str, ...]]) -> bytes:
    """The model description with every output's ``dependencies``: the indices of the inputs it
    follows directly (``feedthrough``, by base name), none for the others. pythonfmu writes none,
    which FMI reads as "depends on every input"."""
    from xml.etree import ElementTree as ET
    root = ET.fromstring(description)
    variables = root.findall("ModelVariables/ScalarVariable")
    base = [v.get("name").split("[")[0] for v in variables]
    inputs = {}
    for index, (v, name) in enumerate(zip(variables, base), start=1):
        if v.get("causality") == "input":
            inputs.setdefault(name, []).append(index)
    for unknown in root.findall("ModelStructure/Outputs/Unknown"):
        follows = feedthrough.get(base[int(unknown.get("index")) - 1], ())
        indices = sorted(i for name in follows for i in inputs.get(name, ()))
        unknown.set("dependencies", " ".join(map(str, indices)))
        if indices:
            unknown.set("dependenciesKind", " ".join(["dependent"] * len(indices)))
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def install_shim(fmu: Path, model: str, shim: Path | None, feedthrough: dict | None = None,
                 compiled: dict | None = None) -> None:
    """Rename pythonfmu's linux64 binary to <model>.pythonfmu.so and put the launcher in its place;
    leave out the binaries of other platforms (pythonfmu ships them, never built or tested here,
    without the launcher and runtime record: a host would load them and fail); give the outputs
    their dependencies (``model_structure``). ``compiled``: the build's bytecode of the modules
    already compiled (``bytecode``), by source and file name."""
    compiled = {} if compiled is None else compiled
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename.startswith("binaries/") and not item.filename.startswith(("binaries/linux64/",)) \
                    and item.filename != "binaries/":
                continue
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                dst.writestr(item, model_structure(data, feedthrough or {}))
            elif shim is not None and item.filename == f"binaries/linux64/{model}.so":
                dst.writestr(f"binaries/linux64/{model}.pythonfmu.so", data)
                dst.write(shim, f"binaries/linux64/{model}.so")
            else:
                dst.writestr(item, data)
            if item.filename.startswith("resources/") and item.filename.endswith(".py"):
                key = (data, Path(item.filename).name)
                if key not in compiled:
                    compiled[key] = bytecode(*key)
                dst.writestr(importlib.util.cache_from_source(item.filename), compiled[key])
        dst.writestr("resources/flapfsi_runtime.txt", runtime_settings())
    tmp.replace(fmu)


def bytecode(source: bytes, file_name: str) -> bytes:
    """``source`` compiled for this Python, checked against the source's hash when imported.

    A host unpacks an FMU into a new folder for each run, where no module has been compiled yet
    (and where PYTHONDONTWRITEBYTECODE or a read-only folder keeps it so): without this, every
    process compiled the FMUs' modules again (about 80 ms for hover's three). A hash, not a
    timestamp, because unpacking does not keep the files' times; another Python version ignores
    it and compiles the source. Compiled once a build (``install_shim``'s ``compiled``): the FMUs
    of a build ship the same modules under their own package names, and a module's code gets
    its real path as its file name when it is imported."""
    with tempfile.TemporaryDirectory(prefix="flapfsi_pyc_") as tmp:
        py, pyc = Path(tmp) / "source.py", Path(tmp) / "source.pyc"
        py.write_bytes(source)
        py_compile.compile(str(py), str(pyc), dfile=file_name, doraise=True,
                           invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
        return pyc.read_bytes()


@contextlib.contextmanager
def build_lock(out_dir: Path):
    """Wait for, then hold, the exclusive lock of a build folder (``<out_dir>/.build.lock``,
    ``flock``: released by the kernel if the process dies)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(out_dir / ".build.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def build_fmus(wing: Path, out_dir: Path, roles=None, table: Path | None = None,
               kinematics_table: Path | None = None) -> dict[str, Path]:
    """Build the FMUs named in ``roles`` (default all) for ``wing`` into ``out_dir``; ``table``
    is shipped in the table FMU as its default table, ``kinematics_table`` in the kinematics
    driver (used when its ``table`` parameter is empty).

    Safe with other processes building into the same folder: each build works in a folder of its
    own, each ``.fmu`` is renamed into place whole, the manifest last, all under ``build_lock``."""
    with build_lock(out_dir):
        return _build_locked(wing, Path(out_dir), roles, table, kinematics_table)


def built_or_build(wing: Path, out_dir: Path, table: Path | None = None) -> dict[str, Path]:
    """The FMUs of ``out_dir`` if they are this source's and this wing's, else build them there;
    concurrent callers wait for one build and then share it."""
    found = built_fmus(wing, out_dir)
    if found is not None:
        return found
    with build_lock(out_dir):
        return built_fmus(wing, out_dir) or _build_locked(wing, Path(out_dir), None, table)


def _build_locked(wing: Path, out_dir: Path, roles, table: Path | None, kinematics_table=None) -> dict[str, Path]:
    wing = Path(wing).resolve()
    WingModel.load(wing)   # refuse a broken wing before building anything
    with tempfile.TemporaryDirectory(prefix=".build-", dir=out_dir) as private:
        built = _build_into(wing, Path(private), roles, table, kinematics_table)
        final = {}
        for name, path in built.items():
            final[name] = out_dir / path.name
            os.replace(path, final[name])
        manifest = {"key": build_key(wing), "source_digest": source_digest(), "wing": str(wing),
                    "fmus": {n: p.name for n, p in final.items()}}
        part = out_dir / "manifest.json.part"
        part.write_text(json.dumps(manifest, indent=2) + "\n")
        os.replace(part, out_dir / "manifest.json")
    return final


@contextlib.contextmanager
def installed_pythonfmu():
    """The installed pythonfmu, imported for the duration of a build. An FMU run in this process
    imports pythonfmu from its own resources if no pythonfmu was imported before; that runtime copy
    has no FMU binaries, and a builder imported from it writes FMUs without any. So hide whatever
    pythonfmu is loaded, and the modules of FMUs running here (``flapfsi_*``, which hold classes of
    that pythonfmu), import the installed one, and put the others back afterwards."""
    import importlib.metadata
    root = Path(importlib.metadata.distribution("pythonfmu").locate_file("pythonfmu")).resolve()
    loaded = sys.modules.get("pythonfmu")
    if loaded is not None and Path(loaded.__file__).resolve().parent == root:
        yield
        return
    saved = {n: m for n, m in sys.modules.items() if _hidden_during_build(n)}
    for n in saved:
        del sys.modules[n]
    sys.path.insert(0, str(root.parent))
    try:
        yield
    finally:
        sys.path.remove(str(root.parent))
        # put back what was loaded, unless its FMU has finished and its folder is gone: then the
        # installed pythonfmu stays, and a stale module would only mislead a later instance
        keep = {n: m for n, m in saved.items() if _still_there(m)}
        for n in [n for n in sys.modules if _hidden_during_build(n)]:
            if "pythonfmu" in keep or not n.startswith("pythonfmu"):
                del sys.modules[n]
        sys.modules.update(keep)


def _still_there(module) -> bool:
    where = getattr(module, "__file__", None)
    return where is None or Path(where).exists()


def _hidden_during_build(name: str) -> bool:
    return name == "pythonfmu" or name.startswith(("pythonfmu.", "flapfsi_"))


def _build_into(wing: Path, out_dir: Path, roles, table: Path | None, kinematics_table=None) -> dict[str, Path]:
    with installed_pythonfmu():
        return _build_with_installed_pythonfmu(wing, out_dir, roles, table, kinematics_table)


def _build_with_installed_pythonfmu(wing: Path, out_dir: Path, roles, table, kinematics_table) -> dict[str, Path]:
    from pythonfmu import builder

    if not any((Path(builder.__file__).parent / "resources" / "binaries").rglob("*.so")):
        raise RuntimeError(f"pythonfmu at {Path(builder.__file__).parent} has no FMU binaries: reinstall pythonfmu")
    FmuBuilder = builder.FmuBuilder
    digest = source_digest()
    built, compiled = {}, {}          # compiled: the modules' bytecode, once a build
    shim_dir = tempfile.TemporaryDirectory(prefix="flapfsi_shim_")
    shim = compile_shim(Path(shim_dir.name) / "flapfsi_shim.so")
    if shim is None:
        warnings.warn("no C compiler (gcc or cc): the FMUs get no launcher and run only in hosts "
                      "that have already started Python", stacklevel=2)
    for name in roles or ROLES:
        role = ROLES[name]
        with tempfile.TemporaryDirectory(prefix="flapfsi_build_") as tmp:
            stage = Path(tmp)
            package = f"flapfsi_{name}_{digest}_lib"
            pkg_dir = _stage_package(stage, package)
            staged_wing = stage / "wing.npz"
            shutil.copy2(wing, staged_wing)
            script = stage / f"flapfsi_{name}_{digest}.py"
            script.write_text(role.entry_script(package))
            files = [pkg_dir] + ([staged_wing] if role.needs_wing else [])
            if name == "kinematics" and kinematics_table is not None:
                from .kinematics import kinematics_table as read_kinematics
                read_kinematics(kinematics_table, 25.0)        # refuse a broken table now
                shutil.copy2(kinematics_table, stage / "kinematics.csv")
                files.append(stage / "kinematics.csv")
            if name == "table" and table is not None:
                from .aero_table import read_table
                read_table(table, WingModel.load(wing))        # refuse a broken table now
                shutil.copy2(table, stage / "table.csv")
                files.append(stage / "table.csv")
            try:
                built[name] = Path(FmuBuilder.build_FMU(
                    script, dest=out_dir / f"{role.model}.fmu", project_files=files,
                    canHandleVariableCommunicationStepSize=True, canGetAndSetFMUstate=True,
                    canSerializeFMUstate=True))
            finally:
                _forget_staged(script.stem, package)
            install_shim(built[name], role.model, shim, role.slave_class().FEEDTHROUGH, compiled)
    shim_dir.cleanup()
    return built


def _forget_staged(script: str, package: str) -> None:
    """pythonfmu's builder imports the entry script (to write the model description), which
    leaves the staged package in sys.modules with its path in the deleted staging folder: an FMU
    of the same build later instantiated in this process would find that stale package, and any
    submodule it imports then fails. Forget them, so instances load the extracted FMU's own."""
    for name in list(sys.modules):
        if name == script or name == package or name.startswith(package + "."):
            del sys.modules[name]


def built_fmus(wing: Path, out_dir: Path, key: str | None = None) -> dict[str, Path] | None:
    """The FMUs in ``out_dir`` if they were built from this source and this wing (``key``: their
    ``build_key``, worked out if not given), else None."""
    manifest = Path(out_dir) / "manifest.json"
    try:
        data = json.loads(manifest.read_text())
    except (OSError, ValueError):
        return None
    if data.get("key") != (key or build_key(wing)) or set(data.get("fmus", {})) != set(ROLES):
        return None
    paths = {n: Path(out_dir) / f for n, f in data["fmus"].items()}
    return paths if all(p.exists() for p in paths.values()) else None
