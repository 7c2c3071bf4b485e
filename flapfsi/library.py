"""flapfsi's built-in FMUs for scenario files: ``kinematics``, ``bet`` and ``structure``.

A scenario names them instead of ``.fmu`` paths and gives the wing in ``[wing] file = ...``.
They are built on demand for that wing and reused while the source and the wing are unchanged:
first ``build/fmus/`` (what ``flapfsi build`` makes), else ``build/fmus/cache/<key>/``, both in
`DEFAULT_BUILD` (the source checkout's, whatever the current folder) unless another is named.
"""
from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path

import flapfsi.scenarios
from flapfsi.flight import flight_problems
from flapfsi.fmus.aero_registry import AERO_MODELS
from flapfsi.fmus.build import (
    ROLES,
    build_inputs,
    build_key,
    built_fmus,
    built_or_build,
    file_parameters,
    role_of_model,
)
from flapfsi.fmus.wing import ZIP_READ_ERRORS, WingFileError, WingModel
from flapfsi.orchestrator.filecache import KNOWN

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = Path(flapfsi.scenarios.__file__).resolve().parent   # the shipped scenarios (package data)
DEFAULT_WING = SCENARIOS / "wings" / "hawkmoth.npz"
def default_build_root() -> Path:
    """Where the built-in FMUs are built and found, wherever flapfsi is run from: a source
    checkout's ``build/fmus`` (where ``make fmus`` builds them), else, for an installed flapfsi,
    the user's cache (``$XDG_CACHE_HOME/flapfsi/fmus``, default ``~/.cache/flapfsi/fmus``)."""
    if (REPO / "pyproject.toml").is_file() and (REPO / "fmus" / "slaves").is_dir():
        return REPO / "build" / "fmus"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "flapfsi" / "fmus"


DEFAULT_BUILD = default_build_root()
PAPER_TABLE = SCENARIOS / "tables" / "paper_table4_cfd.csv"


def default_table(wing: Path) -> Path | None:
    """The table the table FMU ships by default: the paper's Table 4, if it fits the wing's modes."""
    from flapfsi.fmus.aero_table import TableError, read_table
    try:
        read_table(PAPER_TABLE, WingModel.load(wing))
    except (TableError, WingFileError):
        return None
    return PAPER_TABLE


class FlapFsiLibrary:
    section = "wing"
    extra_sections = ("flight",)      # up and body_mass: flapfsi.physical
    builtin_names = tuple(ROLES)

    def __init__(self, build_root: Path = DEFAULT_BUILD):
        self.build_root = Path(build_root)

    @staticmethod
    def wing_path(table: dict, base_dir: Path) -> Path:
        return (Path(base_dir) / table["file"]).resolve() if "file" in table else DEFAULT_WING

    def check_section(self, table: dict, base_dir: Path) -> list[tuple[str, str]]:
        for key in table:
            if key != "file":
                return [(key, "unknown key; expected file")]
        if "file" in table and not isinstance(table["file"], str):
            return [("file", f"expected a path to a wing .npz file, got {table['file']!r}")]
        path = self.wing_path(table, base_dir)
        try:
            problem = KNOWN.of_file("wing check", path, _wing_problem)   # once while unchanged (sweeps)
        except OSError:                                   # missing or unreadable: the loader says which
            problem = _wing_problem(path)
        return [("file", problem)] if problem else []

    @staticmethod
    def check_extra(name: str, table: dict) -> list[tuple[str, str]]:
        return flight_problems(table) if name == "flight" else []

    def check_scenario(self, sc) -> list[tuple[str, str]]:
        """What only this library can see: a declared role is one of ROLE_NAMES, every FMU that
        carries a wing (resources/wing.npz) carries the scenario's wing, and a table FMU's
        wingbeat lasts as long as the scenario's."""
        wing = self.wing_path(sc.library_table, sc.file.parent)
        expected = hashlib.sha256(wing.read_bytes()).hexdigest()
        problems = []
        for inst, spec in sc.source.get("fmus", {}).items():
            role = spec.get("role") if isinstance(spec, dict) else None
            if role is not None and role not in ROLE_NAMES:
                problems.append((f"[fmus.{inst}] role", f"{role!r}: expected one of {', '.join(ROLE_NAMES)}"))
        for inst, path in sc.fmu_files.items():
            carried = fmu_wing_digest(path)
            if carried is not None and carried != expected:
                problems.append((f"[fmus.{inst}] fmu", f"{Path(path).name} was built for another wing than this "
                                 f"scenario's ({wing.name}); build it for that wing (flapfsi build --wing "
                                 f"{wing}) or name the wing it was built for in [wing] file"))
            frequency = _frequency_parameter(sc.fmus[inst].model_description.modelName)
            if frequency is not None and sc.frequency:
                given = {v.name: x for v, x in sc.parameters[inst]}
                f = float(given.get(frequency, sc.fmus[inst].scalars[frequency].start))
                if abs(f - sc.frequency) > 1e-9 * sc.frequency:
                    problems.append((f"[fmus.{inst}.parameters] f", f"{f:g} Hz, but the scenario's flap frequency "
                                     f"is {sc.frequency:g} Hz: the table's wingbeat would drift against "
                                     f"the kinematics; set f = {sc.frequency:g}"))
        return problems

    def file_parameters(self, fmu) -> set[str]:
        """The String parameters of a built-in FMU that name files (a table to read), as its role
        declares them (fmus/build.py): only these become paths; any other String is passed as it
        is, whatever it looks like."""
        return set(file_parameters(fmu.model_description.modelName))

    def identity(self, table: dict, base_dir: Path) -> str:
        """What the built-in FMUs of a scenario depend on: the shipped source and the wing's bytes."""
        return _build_key(self.wing_path(table, base_dir))

    def resolve(self, table: dict, base_dir: Path, names: set[str]) -> dict[str, Path]:
        wing = self.wing_path(table, base_dir)
        key = _build_key(wing)
        found = built_fmus(wing, self.build_root, key)
        if found is None:
            cache = self.build_root / "cache" / key
            # the default table is read only for a build (reading it cost a look-up 2.5 ms)
            found = built_fmus(wing, cache, key) or built_or_build(wing, cache, table=default_table(wing))
        return {n: found[n] for n in names}


ROLE_NAMES = ("kinematics", "aero", "structure")     # what an instance can be in the system (flapfsi.system)


def _frequency_parameter(model_name: str) -> str | None:
    """The parameter of a built-in aerodynamic FMU that sets its period (a table's ``f``), or None."""
    role = role_of_model(model_name)
    model = AERO_MODELS.get(role.aero_model) if role is not None and role.aero_model else None
    return getattr(model, "frequency_parameter", None)


def _build_key(wing: Path) -> str:
    """``build_key``, worked out once while the source and the wing are unchanged (a sweep checks
    each case's FMUs against it: reading the files twice a case cost 3 ms)."""
    return KNOWN.of_files("build key", build_inputs(wing), lambda: build_key(wing))


def _wing_problem(path: Path) -> str | None:
    """Why the wing file cannot be used, or None."""
    try:
        WingModel.load(path)
    except WingFileError as exc:
        return str(exc)
    return None


def fmu_wing_bytes(path: Path) -> bytes | None:
    """The bytes of the wing an FMU carries (its resources/wing.npz), None if it carries none or
    is no readable archive."""
    try:
        with zipfile.ZipFile(path) as z:
            return z.read("resources/wing.npz") if "resources/wing.npz" in z.namelist() else None
    except ZIP_READ_ERRORS:
        return None


def fmu_wing_digest(path: Path) -> str | None:
    """sha256 of the wing an FMU carries (its resources/wing.npz), None if it carries none."""
    def digest(p: Path):
        data = fmu_wing_bytes(p)
        return None if data is None else hashlib.sha256(data).hexdigest()
    return KNOWN.of_file("carried wing sha256", path, digest)
