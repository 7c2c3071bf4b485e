"""Pack the slaves into FMI 2.0 co-simulation ``.fmu`` files with pythonfmu.

pythonfmu imports an FMU's modules by name, process-wide, so two FMUs that ship a module of the
same name would silently share the first one's code (and look up submodules in the first one's
folder, which may be gone). Each FMU therefore ships this package's physics and slave modules as
its own package ``flapfsi_<role>_<digest>_lib``, with an entry script ``flapfsi_<role>_<digest>.py``;
the digest is that of the shipped source, so no two FMUs share a module name unless they are the
same FMU built from the same source.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .wing import WingModel

PACKAGE_DIR = Path(__file__).parent
# What the slaves import; the rest of the package (builder, plate FE, reference solvers) is
# build- or analysis-time only and would drag scikit-fem or scipy into the FMUs.
SHIPPED = ("__init__.py", "kinematics.py", "wing.py", "bet.py", "modal.py", "slaves/*.py")


# pythonfmu 0.7's loader re-runs the entry script in its module's namespace on every
# fmi2Instantiate and then releases a reference to that namespace it never took (a borrowed
# PyModule_GetDict result), so the second instance, or interpreter exit, touches freed memory.
# The script therefore takes one reference to its own namespace each time it runs.
ENTRY_SCRIPT = '''"""Entry point of the {model} FMU (flapfsi); pythonfmu imports it by name."""
import sys

sys.__dict__.setdefault("_flapfsi_namespaces", []).append(globals())  # see fmus/build.py

from {package}.slaves.{module} import {model}  # noqa: E402,F401
'''


@dataclass(frozen=True)
class FmuRole:
    module: str          # module under fmus.slaves
    model: str           # slave class = model identifier = file stem
    needs_wing: bool


ROLES = {
    "kinematics": FmuRole("kinematics_driver", "KinematicsDriver", needs_wing=False),
    "bet": FmuRole("bet_load", "BetLoad", needs_wing=True),
    "structure": FmuRole("modal_structure", "ModalStructure", needs_wing=True),
}


def shipped_sources() -> list[Path]:
    return sorted(p for pattern in SHIPPED for p in PACKAGE_DIR.glob(pattern))


def source_digest() -> str:
    h = hashlib.sha256()
    for p in shipped_sources():
        h.update(p.relative_to(PACKAGE_DIR).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:12]


def build_key(wing: Path) -> str:
    """What a set of built FMUs depends on: the shipped source and the wing file's bytes."""
    return f"{source_digest()}-{file_digest(wing)}"


def _stage_package(stage: Path, package: str) -> Path:
    dest = stage / package
    for src in shipped_sources():
        target = dest / src.relative_to(PACKAGE_DIR)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)
    return dest


def build_fmus(wing: Path, out_dir: Path, roles=None) -> dict[str, Path]:
    """Build the FMUs named in ``roles`` (default all) for ``wing`` into ``out_dir``."""
    from pythonfmu.builder import FmuBuilder

    wing = Path(wing).resolve()
    WingModel.load(wing)   # refuse a broken wing before building anything
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = source_digest()
    built = {}
    for name in roles or ROLES:
        role = ROLES[name]
        with tempfile.TemporaryDirectory(prefix="flapfsi_build_") as tmp:
            stage = Path(tmp)
            package = f"flapfsi_{name}_{digest}_lib"
            pkg_dir = _stage_package(stage, package)
            staged_wing = stage / "wing.npz"
            shutil.copy2(wing, staged_wing)
            script = stage / f"flapfsi_{name}_{digest}.py"
            script.write_text(ENTRY_SCRIPT.format(model=role.model, package=package, module=role.module))
            files = [pkg_dir] + ([staged_wing] if role.needs_wing else [])
            built[name] = Path(FmuBuilder.build_FMU(
                script, dest=out_dir / f"{role.model}.fmu", project_files=files,
                canHandleVariableCommunicationStepSize=True))
    manifest = {"key": build_key(wing), "source_digest": digest, "wing": str(wing),
                "fmus": {n: p.name for n, p in built.items()}}
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return built


def built_fmus(wing: Path, out_dir: Path) -> dict[str, Path] | None:
    """The FMUs in ``out_dir`` if they were built from this source and this wing, else None."""
    manifest = Path(out_dir) / "manifest.json"
    try:
        data = json.loads(manifest.read_text())
    except (OSError, ValueError):
        return None
    if data.get("key") != build_key(wing) or set(data.get("fmus", {})) != set(ROLES):
        return None
    paths = {n: Path(out_dir) / f for n, f in data["fmus"].items()}
    return paths if all(p.exists() for p in paths.values()) else None
