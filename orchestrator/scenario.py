"""Scenario files: TOML that names FMUs, parameters, connections, time and outputs.

The whole schema (see docs/scenarios.md)::

    title = "..."                          # optional
    [<library section>]                     # e.g. [wing]; checked by the FMU library, not here
    [fmus.<instance>]
    fmu = "kinematics" | "path/to.fmu"      # built-in name of the FMU library, or a file
    parameters = { name = value, vec = [..], vec2 = 0.5, "vec[2]" = value, angle = "60 deg" }
    [time]
    start = 0.0                             # s, optional
    stop = 1.0 | wingbeats = 25             # wingbeats needs flap_frequency
    step = 4e-4 | steps_per_wingbeat = 100  # steps_per_wingbeat needs flap_frequency
    flap_frequency = "kinematics.f"         # parameter holding the fundamental frequency [Hz], or
    period = 0.04                           # the period itself [s]
    [coupling]
    scheme = "gauss-seidel" | "jacobi"
    connections = ["a.y -> b.u", ...]       # whole FMI arrays by base name, or scalars
    [output]
    record = ["a", "b.y", ...]              # instances (all outputs) or variables; default all
    harmonics = ["b.y", ...]                # summary harmonics over the last period
    orders = [1, 3]

Everything is checked before anything runs; a mistake raises ``ScenarioError`` naming the file,
the key and what was expected. Paths are relative to the scenario file.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from .coupling import ImplicitSettings
from .filecache import file_digest
from .fmi import LoadedFmu, Variable, load_fmu
from .graph import strongly_connected_components
from .outputs import special_file
from .schema import SCENARIO, ScenarioError, with_section
from .schema import check as check_structure

IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\Z")
ARRAY_KEY = re.compile(r"^(?P<base>.+)\[\d+\]\Z")
SCHEMES = ("gauss-seidel", "jacobi", "implicit")   # orchestrator.schemes
ACCELERATIONS = ("constant", "aitken", "iqn-ils")
PREDICTORS = ("constant", "linear", "quadratic")   # [coupling.implicit] predictor: its index is the degree
ANGLE = re.compile(r"^\s*(?P<value>[-+0-9.eE]+)\s*deg\s*\Z")
INT32 = (-2 ** 31, 2 ** 31 - 1)
MAX_STEPS = 10 ** 8          # a run of more steps would take hours and its results gigabytes
MIN_SAMPLES = 10             # fewer samples per period of the highest harmonic: a warning
RESOLUTION = 1e-9            # the step must be this fraction of the times it is added to


class FmuLibrary(Protocol):
    """Built-in FMUs a scenario may name instead of a path (flapfsi's: kinematics, bet, structure)."""

    section: str                     # the scenario table the library reads, e.g. "wing"
    extra_sections: tuple[str, ...]  # tables the library checks and its tools read, e.g. "flight"
    builtin_names: tuple[str, ...]

    def check_section(self, table: dict, base_dir: Path) -> list[tuple[str, str]]: ...
    def check_extra(self, name: str, table: dict) -> list[tuple[str, str]]: ...
    def resolve(self, table: dict, base_dir: Path, names: set[str]) -> dict[str, Path]: ...
    def identity(self, table: dict, base_dir: Path) -> str: ...    # what the built-in FMUs depend on
    def check_scenario(self, sc: Scenario) -> list[tuple[str, str]]: ...   # cross-FMU checks (key, message)
    def file_parameters(self, fmu: LoadedFmu) -> set[str]: ...   # the String parameters that name files


@dataclass
class Connection:
    text: str
    source: str
    target: str
    source_vars: list[Variable]
    target_vars: list[Variable]


@dataclass
class AutoStep:
    """``steps_per_wingbeat = "auto"``: refine (doubling from ``first``, at most ``largest``) until
    the estimated relative error of every harmonic of ``on`` is below ``tolerance``."""
    tolerance: float
    on: list[str]          # "instance.variable" of [output] harmonics
    first: int
    largest: int


@dataclass(frozen=True)
class TimeGrid:
    """A run's communication grid: ``n_steps`` steps of ``step`` seconds from ``start`` to
    ``stop``, and the frequency of a periodic run (None without one). Made by the
    rules of the [time] table (``time_grid``), also when changed (``with_steps``, ``truncated``)."""

    start: float
    stop: float
    step: float
    n_steps: int
    frequency: float | None            # 1 / period: [time] flap_frequency's parameter, or 1 / [time] period
    last_step: float | None = None      # ``last_step = "shorten"``: the last step, shorter, that ends at stop

    @property
    def period(self) -> float | None:
        return 1.0 / self.frequency if self.frequency else None

    def step_size(self, k: int) -> float:
        """The length of step ``k`` (from 0)."""
        return self.last_step if self.last_step is not None and k == self.n_steps - 1 else self.step

    def time_of(self, k: int) -> float:
        """The time at the end of ``k`` steps: ``start + k step``, and ``stop`` after a shortened last step."""
        return self.stop if self.last_step is not None and k == self.n_steps else self.start + k * self.step

    def with_steps(self, steps_per_period, file=None) -> TimeGrid:
        """The same start and stop at ``steps_per_period`` steps per period, checked as the
        scenario file's ``[time] steps_per_wingbeat`` is."""
        key = "[time] steps_per_wingbeat"
        if self.period is None:
            raise ScenarioError(file, key, "needs flap_frequency = \"instance.parameter\"")
        per = _steps_per_period(file, key, steps_per_period)
        return time_grid(file, self.start, self.stop, self.period / per, self.frequency, key, "[time] stop", per)

    def truncated(self, n_steps: int, file=None) -> TimeGrid:
        """The first ``n_steps`` steps of this grid."""
        n = int(_number(file, "[time] stop", n_steps, positive=True, integer=True))
        return time_grid(file, self.start, self.start + n * self.step, self.step, self.frequency,
                         "[time] step", "[time] stop")


def time_grid(file, start: float, stop: float, step: float, frequency: float | None, step_key: str, stop_key: str,
              per: int | None = None, shorten: bool = False) -> TimeGrid:
    """The grid of [time]'s rules: a step that divides the period (given as ``per`` steps per
    period, checked by _steps_per_period, or in seconds), resolvable at the run's times, a whole number of at most MAX_STEPS
    steps from start to a later stop. ``step_key``, ``stop_key``: what an error names."""
    period = 1.0 / frequency if frequency else None
    if per is None and period is not None:
        ratio = period / step
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ScenarioError(file, step_key, f"{step!r} s does not divide the "
                                f"period {period!r} s ({ratio:.6g} steps); use steps_per_wingbeat")
    if stop <= start:
        raise ScenarioError(file, stop_key, f"{stop!r} s is not after start {start!r} s")
    latest = max(abs(start), abs(stop))
    if step < RESOLUTION * latest:
        raise ScenarioError(file, "[time] start", f"steps of {step:.3g} s cannot be resolved at t = {latest:.3g} s "
                            f"(a double resolves {latest * 2.2e-16:.2g} s there); start nearer 0")
    steps = (stop - start) / step
    if steps > MAX_STEPS:
        raise ScenarioError(file, stop_key, f"{steps:.3g} steps of {step:.3g} s: at most {MAX_STEPS:.0e} "
                            f"(hours of stepping, gigabytes of results); use a longer step or a shorter run")
    n_steps = int(round(steps))
    if abs(steps - n_steps) > 1e-9 * steps:
        lo, hi = math.floor(steps), math.ceil(steps)
        if shorten:              # as fmpy does: whole steps, then one shorter step that ends at stop
            return TimeGrid(float(start), float(stop), float(step), lo + 1, frequency, stop - (start + lo * step))
        raise ScenarioError(file, "[time] stop", f"{stop - start!r} s is not a whole number of steps of {step!r} s "
                            f"({steps:.6g}): give stop = {start + lo * step:.12g} ({lo} steps) or "
                            f"{start + hi * step:.12g} ({hi} steps), a step that divides the run, or "
                            f"last_step = \"shorten\" (a shorter last step ends at stop, as fmpy's simulate_fmu does)")
    return TimeGrid(float(start), float(stop), float(step), n_steps, frequency)


def _steps_per_period(file, key: str, value) -> int:
    per = _number(file, key, value, positive=True, integer=True)
    if per > MAX_STEPS:
        raise ScenarioError(file, key, f"{per} steps per period: at most {MAX_STEPS}")
    return per


@dataclass
class Scenario:
    file: Path
    title: str
    fmu_files: dict[str, Path]                 # instance -> .fmu
    fmu_refs: dict[str, str]                   # instance -> what the scenario wrote (built-in name or path)
    fmus: dict[str, LoadedFmu]
    parameters: dict[str, list[tuple[Variable, object]]]
    time: TimeGrid
    scheme: str
    connections: list[Connection]
    record: list[tuple[str, Variable]]
    harmonics: list[tuple[str, Variable]]
    orders: list[int]
    library_table: dict = field(default_factory=dict)
    sections: dict = field(default_factory=dict)            # the library's other tables (e.g. [flight]), as it checked them
    implicit: ImplicitSettings | None = None
    warnings: list[str] = field(default_factory=list)       # said before the run, kept in the summary
    auto_step: AutoStep | None = None                      # steps_per_wingbeat = "auto" (flapfsi run)
    identity: str = ""                                     # scenario_identity: what its results depend on
    source: dict = field(default_factory=dict, repr=False)  # the tables it was loaded from
    loaded_with: tuple = field(default=(None, ()), repr=False)   # (library, data_dirs) it was loaded with

    # the grid's values, read-only: a new grid comes only through with_steps / with_time
    start = property(lambda self: self.time.start)
    stop = property(lambda self: self.time.stop)
    step = property(lambda self: self.time.step)
    n_steps = property(lambda self: self.time.n_steps)
    frequency = property(lambda self: self.time.frequency)
    period = property(lambda self: self.time.period)

    def with_time(self, grid: TimeGrid) -> Scenario:
        """A copy on another grid of the same period, its harmonic checks made again.

        Parameters
        ----------
        grid : TimeGrid
            The new start, stop and step (``sc.time.with_steps(n, file)`` makes one).

        Returns
        -------
        Scenario
        """
        warnings = [w for w in self.warnings if w not in _harmonic_checks(
            self.file, self.harmonics, self.orders, self.frequency, self.step, self.stop - self.start)]
        warnings += _harmonic_checks(self.file, self.harmonics, self.orders, grid.frequency, grid.step,
                                     grid.stop - grid.start)
        return dataclasses.replace(self, time=grid, warnings=warnings)

    def with_steps(self, steps_per_period: int) -> Scenario:
        """A copy at ``steps_per_period`` steps per period (same start and stop), checked by
        the scenario file's rules.

        Parameters
        ----------
        steps_per_period : int
            Communication steps in one period.

        Returns
        -------
        Scenario
        """
        return self.with_time(self.time.with_steps(steps_per_period, self.file))

    def with_changes(self, parameters: dict | None = None, tables: dict | None = None) -> Scenario:
        """The scenario loaded again, with every check, from its tables changed.

        Parameters
        ----------
        parameters : dict, optional
            ``{"instance.name": value}``, as a scenario file writes them.
        tables : dict, optional
            ``{"table": {key: value}}``, merged into the top-level tables (e.g. ``time``, ``wing``).

        Returns
        -------
        Scenario
        """
        data = copy.deepcopy(self.source)
        for name, value in (parameters or {}).items():
            inst, dot, var = str(name).partition(".")
            if not dot or not isinstance(data.get("fmus", {}).get(inst), dict):
                raise ScenarioError(self.file, str(name), f"expected <instance>.<parameter> of one of "
                                    f"{', '.join(data.get('fmus', {})) or 'no instances'}")
            data["fmus"][inst].setdefault("parameters", {})[var] = value
        for table, values in (tables or {}).items():
            data[table] = {**data.get(table, {}), **values}
        library, data_dirs = self.loaded_with
        try:
            out = load_scenario(self.file, library, data_dirs=data_dirs, data=data)
        except ScenarioError as exc:       # the change is wrong, not the file: say so
            change = ", ".join([f"{k}={v!r}" for k, v in (parameters or {}).items()]
                               + [f"[{t}] {k}={v!r}" for t, vs in (tables or {}).items() for k, v in vs.items()])
            raise ScenarioError(f"{exc.file} as changed in Python ({change})", exc.key, exc.message) from None
        return out if type(self) is Scenario else type(self)(**{
            f.name: getattr(out, f.name) for f in dataclasses.fields(out)})


def _number(file, key, value, positive=False, integer=False):
    ok = isinstance(value, int if integer else (int, float)) and not isinstance(value, bool)
    if not ok or (not integer and not math.isfinite(value)):
        kind = "an integer" if integer else "a number"
        raise ScenarioError(file, key, f"expected {kind}, got {value!r}")
    if positive and value <= 0:
        raise ScenarioError(file, key, f"expected a positive value, got {value!r}")
    return value


def angle(file, key, text: str) -> float | None:
    """``"<x> deg"`` in radians; None if ``text`` is not written that way."""
    m = ANGLE.match(text)
    if not m:
        return None
    try:
        return math.radians(float(m["value"]))
    except ValueError:
        raise ScenarioError(file, key, f"{text!r}: {m['value']!r} is not a number of degrees") from None


def check_range(file, key, var: Variable, value) -> None:
    """Refuse a value outside the range the FMU declares for ``var`` (its min and max)."""
    lo, hi = var.min, var.max
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        u = f" {var.unit}" if var.unit and var.unit != "1" else ""
        bounds = f"{lo:g} .. {hi:g}" if lo is not None and hi is not None else (
            f">= {lo:g}" if lo is not None else f"<= {hi:g}")
        about = f" ({var.description})" if var.description else ""
        raise ScenarioError(file, key, f"{var.name} = {value!r}{u}: outside {bounds}{u}, the range the FMU "
                                       f"declares{about}")


def _parameter_value(file, key, var: Variable, value, data_dirs=(), names_file=False):
    """Convert a TOML value to the FMI type of ``var`` (Real accepts "<x> deg" when unit is rad;
    a String declared to name a file, ``names_file``, becomes that file's absolute path; any
    other String is passed as it is, whatever it looks like), checked against the range the FMU
    declares."""
    if var.type == "Real":
        if isinstance(value, str):
            radians = angle(file, key, value) if var.unit == "rad" else None
            if radians is None:
                hint = ' or "<value> deg"' if var.unit == "rad" else ""
                raise ScenarioError(file, key, f"expected a number{hint} for Real {var.name}, got {value!r}")
            value = radians
        value = float(_number(file, key, value))
        check_range(file, key, var, value)
        return value
    if var.type == "Integer":
        value = int(_number(file, key, value, integer=True))
        if not INT32[0] <= value <= INT32[1]:
            raise ScenarioError(file, key, f"{value} is outside the range of an FMI Integer "
                                           f"({INT32[0]} .. {INT32[1]})")
        check_range(file, key, var, value)
        return value
    if var.type == "Enumeration":          # an item's value, or its name
        names = dict(var.items)
        if isinstance(value, str) and value in names:
            return names[value]
        if isinstance(value, bool) or not isinstance(value, int) or (var.items and value not in names.values()):
            listed = ", ".join(f"{n} = {v}" for n, v in var.items) or "whole numbers"
            raise ScenarioError(file, key, f"expected an item of Enumeration {var.name} ({listed}), got {value!r}")
        return value
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise ScenarioError(file, key, f"expected true or false for Boolean {var.name}, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ScenarioError(file, key, f"expected a string for String {var.name}, got {value!r}")
    return _file_value(file, key, value, data_dirs) if names_file else value


def _file_value(file, key, value: str, data_dirs=()) -> str:
    """A String parameter declared to name a file becomes the file's absolute path (relative to
    the scenario's folder), which must lie inside that folder or a folder the user named
    (``data_dirs``): a scenario from someone else cannot make an FMU read /etc/passwd. An empty
    string stays empty (the FMU's default)."""
    base = Path(file).parent
    if not value:
        return value
    target = (base / value).resolve()
    roots = [base.resolve(), *(Path(d).resolve() for d in data_dirs)]
    if not any(target.is_relative_to(r) for r in roots):
        where = " or ".join(str(r) for r in roots)
        raise ScenarioError(file, key, f"{value!r} lies outside the scenario's folder ({where}); a file a scenario "
                            f"names must be inside it, or in a folder you allow with --data-dir")
    kind = special_file(target, follow_links=True)
    if kind is not None:
        raise ScenarioError(file, key, f"{value!r}: {target} is not a regular file ({kind}): a file a scenario "
                                       f"names is read as data")
    if not target.is_file():
        raise ScenarioError(file, key, f"{value!r}: no such file (looked for {target})")
    return str(target)


def reference_parts(ref: str) -> tuple[str, str]:
    """``instance.variable`` as (instance, variable): either part may be written in double quotes
    (``"my fmu".y``, ``a."x-y"``) when it holds a space, a dot, a dash or a ``>``; unquoted, the
    instance ends at the first dot and the variable is the rest (``a.body.r[1]``)."""
    if ref.startswith('"'):
        end = ref.find('"', 1)
        if end < 0:
            return ref, ""
        inst, rest = ref[1:end], ref[end + 1:]
        name = rest[1:] if rest.startswith(".") else rest
    else:
        inst, _, name = ref.partition(".")
    if len(name) >= 2 and name.startswith('"') and name.endswith('"'):
        name = name[1:-1]
    return inst, name


def written_reference(inst: str, name: str) -> str:
    """``instance.variable`` as a scenario writes it, each part in double quotes where it needs
    them (``reference_parts`` reads it back)."""
    def part(text, dots_ok):
        plain = text and not re.search(r'[\s"]|->' + ("" if dots_ok else r"|\."), text)
        return text if plain else f'"{text}"'
    return f"{part(inst, False)}.{part(name, True)}"


def split_connection(text: str) -> tuple[str, str] | None:
    """``source -> target`` as its two references, the arrow found outside quotes; None unless
    there is exactly one arrow and two references."""
    arrows, quoted = [], False
    for i, c in enumerate(text):
        if c == '"':
            quoted = not quoted
        elif not quoted and text.startswith("->", i):
            arrows.append(i)
    if len(arrows) != 1 or quoted:
        return None
    src, dst = text[:arrows[0]].strip(), text[arrows[0] + 2:].strip()
    return (src, dst) if src and dst else None


def _variable(file, key, scenario_fmus: dict[str, LoadedFmu], ref: str, causality: str | None,
              allow_instance=False) -> tuple[str, list[Variable]]:
    """Resolve ``instance.variable`` (or ``instance`` alone when allowed; ``reference_parts``)."""
    inst, name = reference_parts(ref)
    if inst not in scenario_fmus:
        raise ScenarioError(file, key, f"{ref!r}: no FMU instance {inst!r}; instances are "
                                       f"{', '.join(scenario_fmus)}")
    fmu = scenario_fmus[inst]
    if not name:
        if allow_instance:
            outs = [v for n in fmu.names("output") for v in fmu.lookup(n)]
            return inst, outs
        raise ScenarioError(file, key, f"{ref!r}: expected instance.variable")
    vars_ = fmu.lookup(name)
    if vars_ is None:
        listed = fmu.names(causality) if causality else fmu.names()
        kind = f"its {causality}s" if causality else "its variables"
        raise ScenarioError(file, key, f"{ref!r}: {inst} ({fmu.path.name}) has no variable {name!r}; "
                                       f"{kind}: {', '.join(listed) or 'none'}")
    if causality and any(v.causality != causality for v in vars_):
        raise ScenarioError(file, key, f"{ref!r}: {name} is {vars_[0].causality}, expected {causality}")
    return inst, vars_


MAX_SCENARIO_BYTES = 16 << 20     # a scenario or sweep file (hover.toml: 2 kB)


def read_toml(file: Path) -> dict:
    """A TOML file's contents (a UTF-8 byte-order mark is allowed); a missing or unreadable
    file, text that is not UTF-8, or bad syntax is a ScenarioError."""
    try:
        kind = special_file(file, follow_links=True)
        if kind not in (None, "a folder"):     # a folder: said below
            raise ScenarioError(file, "(file)", f"not a regular file ({kind}): a scenario is a TOML file")
        with open(file, "rb") as fh:           # bounded: a file from someone else never fills the memory
            data = fh.read(min(os.fstat(fh.fileno()).st_size, MAX_SCENARIO_BYTES) + 1)
        if len(data) > MAX_SCENARIO_BYTES:
            raise ScenarioError(file, "(file)", f"larger than {MAX_SCENARIO_BYTES >> 20} MiB: not a scenario file")
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(file, "(file)", "no such file") from None
    except IsADirectoryError:
        raise ScenarioError(file, "(file)", "is a folder, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(file, "(file)", f"cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        line = exc.object[:exc.start].count(b"\n") + 1
        raise ScenarioError(file, "(file)", f"not UTF-8 text (byte {exc.object[exc.start]:#04x} on line {line}); "
                                            f"save it as UTF-8") from None
    try:
        return tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "(syntax)", f"not valid TOML: {exc}") from None


def load_scenario(path, library: FmuLibrary | None = None, library_overrides: dict | None = None,
                  data_dirs=(), data: dict | None = None) -> Scenario:
    """Read and check a scenario file; ``library_overrides`` replace keys of the library table;
    ``data_dirs``: folders besides the scenario's own that the files it names may lie in.
    ``data``: the scenario's tables as a dict instead of the file's (``path`` then only names it
    and is where its relative paths start). First the structure (orchestrator.schema), then each
    section against the FMUs."""
    file = Path(path)
    data = read_toml(file) if data is None else copy.deepcopy(data)
    source = copy.deepcopy(data)
    extra = tuple(getattr(library, "extra_sections", ()))
    schema = with_section(SCENARIO, library.section if library else None)
    for name in extra:
        schema = with_section(schema, name)
    check_structure(file, data, schema)
    title = data.get("title")
    if isinstance(title, str) and not title.isprintable():
        raise ScenarioError(file, "title", "holds control characters (a NUL, a newline, an escape): a title is "
                                           "one line of text")
    lib_table = _library_section(file, data, library, library_overrides)
    sections = {}
    for name in extra:
        sections[name] = dict(data.get(name, {}))
        for key, msg in library.check_extra(name, sections[name]):
            raise ScenarioError(file, f"[{name}] {key}", msg)
    fmu_files, fmus = _load_fmus(file, data.get("fmus", {}), library, lib_table)
    declared = getattr(library, "file_parameters", None)
    parameters = {inst: _parameters(file, inst, fmus[inst], spec.get("parameters", {}), data_dirs,
                                    declared(fmus[inst]) if declared else set())
                  for inst, spec in data["fmus"].items()}
    tt = _with_default_experiment(file, dict(data.get("time", {})), fmus)
    auto = _auto_step(file, tt)
    grid = _time(file, tt, fmus, parameters)
    frequency, step = grid.frequency, grid.step
    ct = data.get("coupling", {})
    scheme = ct.get("scheme", "gauss-seidel")
    if scheme not in SCHEMES:
        raise ScenarioError(file, "[coupling] scheme", f"unknown scheme {scheme!r}; expected one of {', '.join(SCHEMES)}")
    connections = _connections(file, ct.get("connections", []), fmus)
    if ct.get("implicit") and scheme != "implicit":
        raise ScenarioError(file, "[coupling.implicit]", f"only for scheme = \"implicit\" (scheme is {scheme!r})")
    implicit = _implicit_settings(file, ct.get("implicit", {}), fmus, connections) if scheme == "implicit" else None
    ot = data.get("output", {})
    record = _refs(file, ot, "record", list(fmus), fmus)
    harm = _refs(file, ot, "harmonics", [], fmus)
    record += [r for r in harm if r not in record]
    if harm and frequency is None:
        raise ScenarioError(file, "[output] harmonics", "needs [time] flap_frequency or period to know the period")
    orders = ot.get("orders", [1, 3])
    if not orders or any(n < 1 for n in orders):
        raise ScenarioError(file, "[output] orders", f"expected a list of positive integers, got {orders!r}")
    sc = Scenario(file=file, title=data.get("title", file.stem), fmu_files=fmu_files,
                  fmu_refs={i: spec["fmu"] for i, spec in data["fmus"].items()}, fmus=fmus, parameters=parameters,
                  time=grid, scheme=scheme, connections=connections, record=record, harmonics=harm, orders=orders,
                  library_table=lib_table, sections=sections, implicit=implicit, auto_step=auto,
                  identity=scenario_identity(file, source, library),
                  source=source, loaded_with=(library, tuple(data_dirs)),
                  warnings=_harmonic_checks(file, harm, orders, frequency, step, grid.stop - grid.start))
    if auto is not None:
        names = {f"{i}.{v.name.split('[')[0]}" for i, v in harm}
        for name in auto.on or sorted(names):
            if name not in names:
                raise ScenarioError(file, "[time] tolerance_on", f"{name!r} is not in [output] harmonics "
                                    f"({', '.join(sorted(names)) or 'none'})")
        auto.on = auto.on or sorted(names)
    for key, msg in (library.check_scenario(sc) if hasattr(library, "check_scenario") else []):
        raise ScenarioError(file, key, msg)
    return sc


def reload_scenario(summary: dict, library) -> Scenario:
    """The scenario a run's summary.json was made of, loaded again from the tables the summary
    keeps (as the run had them: ``--wing`` and changes made in Python included; a run older than
    that from its file). ScenarioError if it no longer loads, or if a file it names changed since
    the run (its identity is then not the run's)."""
    path = summary.get("scenario")
    if not isinstance(path, str) or not path:
        raise ScenarioError(Path("summary.json"), "scenario", "the run names no scenario")
    tables, dirs = summary.get("tables"), summary.get("data_dirs") or []
    if tables is not None and not isinstance(tables, dict):
        raise ScenarioError(Path(path), "tables", "summary.json's tables are not a table")
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise ScenarioError(Path(path), "data_dirs", "summary.json's data_dirs are not a list of folders")
    if tables is None and not Path(path).is_file():
        raise ScenarioError(Path(path), "scenario", "no such file, and the run keeps no tables of it")
    sc = load_scenario(path, library, data_dirs=dirs, data=tables)
    if sc.identity != summary.get("identity"):
        raise ScenarioError(Path(path), "identity", "a file it names (wing, table, FMU) or the built-in FMUs' "
                            "source changed since this run: run the scenario again")
    return sc


def parameter_values(sc: Scenario, inst: str) -> dict:
    """Every parameter of an instance as the run gives it: the FMU's start values, overridden by
    the scenario's (Booleans as bool, Integers as int, Reals as float)."""
    out = {}
    for name, var in sc.fmus[inst].scalars.items():
        if var.causality == "parameter" and var.start is not None:
            convert = {"Real": float, "Integer": int, "Enumeration": int,
                       "Boolean": lambda v: v is True or str(v).lower() in ("true", "1")}
            out[name] = convert.get(var.type, lambda v: v)(var.start)
    out.update({var.name: value for var, value in sc.parameters[inst]})
    return out


def _canonical(data: dict) -> bytes:
    """A scenario's tables as bytes that name their contents, however they were given."""
    import json
    return json.dumps(data, sort_keys=True, default=str).encode()


def scenario_identity(file, data: dict, library) -> str:
    """What a run of the scenario depends on: its tables as parsed (a file and a dict of the same
    tables are one scenario; comments and layout do not count), every file it names (FMUs,
    tables, the library's section such as its wing) and, for built-in FMUs, the library's build
    identity (their source and wing). Runs, sweeps and reports that reuse results compare it."""
    h = hashlib.sha256(_canonical(data))
    base = Path(file).parent
    named = []
    for spec in (data.get("fmus") or {}).values():
        if isinstance(spec, dict):
            named.append(spec.get("fmu"))
            named += list((spec.get("parameters") or {}).values())
    section = getattr(library, "section", None)
    named += list((data.get(section) or {}).values()) if section else []
    for value in named:
        if isinstance(value, str) and value and (base / value).is_file():
            h.update(b"\0" + file_digest(base / value).encode())
    if library is not None and hasattr(library, "identity"):
        h.update(b"\0" + library.identity(data.get(section) or {}, base).encode())
    return h.hexdigest()[:16]


def _library_section(file, data: dict, library, overrides) -> dict:
    """The FMU library's own table (e.g. [wing]), with the overrides, as the library checks it."""
    if library is None:
        return {}
    table = dict(data.get(library.section, {}))
    table.update(overrides or {})
    for key, msg in library.check_section(table, file.parent):
        raise ScenarioError(file, f"[{library.section}] {key}", msg)
    return table


def _load_fmus(file, fmus_table: dict, library, lib_table: dict):
    """``(instance -> .fmu path, instance -> LoadedFmu)``: built-in names resolved by the library."""
    if not fmus_table:
        raise ScenarioError(file, "[fmus]", "no FMUs; expected [fmus.<instance>] tables with fmu = ...")
    builtin = set(library.builtin_names) if library else set()
    names = f"({', '.join(sorted(builtin)) or 'none'})"
    needed, fmu_files = set(), {}
    for inst, spec in fmus_table.items():
        key = f"[fmus.{inst}]"
        if not IDENTIFIER.match(inst):
            raise ScenarioError(file, key, "instance names must be identifiers (letters, digits, _)")
        ref = spec.get("fmu")
        if not isinstance(ref, str):
            raise ScenarioError(file, f"{key} fmu", f"expected a built-in name {names} or a path to a .fmu, got {ref!r}")
        if ref.endswith(".fmu"):
            p = (file.parent / ref).resolve()
            if not p.is_file():
                raise ScenarioError(file, f"{key} fmu", f"no such file {p}")
            fmu_files[inst] = p
        elif ref in builtin:
            needed.add(ref)
        else:
            raise ScenarioError(file, f"{key} fmu", f"unknown FMU {ref!r}; expected a built-in name {names} "
                                                    f"or a path ending in .fmu")
    if needed:
        built = library.resolve(lib_table, file.parent, needed)
        fmu_files.update({inst: built[spec["fmu"]] for inst, spec in fmus_table.items() if spec["fmu"] in built})
    fmus = {}
    for inst in fmus_table:
        try:
            fmus[inst] = load_fmu(fmu_files[inst])
        except Exception as exc:  # noqa: BLE001 - a broken .fmu file is a scenario mistake
            raise ScenarioError(file, f"[fmus.{inst}] fmu", f"cannot read {fmu_files[inst]}: {exc}") from None
    return fmu_files, fmus


def _parameters(file, inst: str, fmu: LoadedFmu, params: dict, data_dirs=(), files=frozenset()
                ) -> list[tuple[Variable, object]]:
    """The ``[fmus.<inst>.parameters]`` table as (variable, value) pairs of the FMU's types;
    ``files``: the String parameters that name files (the library's declaration)."""
    key = f"[fmus.{inst}.parameters]"
    settable = [n for n in fmu.names() if all(settable_before_init(v) for v in fmu.lookup(n))]
    out = []
    for name, value in params.items():
        element = ARRAY_KEY.match(name)
        if element and element["base"] in params:
            array = element["base"]
            raise ScenarioError(file, f"{key} {name}", f"{array} already sets every element of {array}; "
                                                       f"give either {array} (one value or a list) or its elements")
        vars_ = fmu.lookup(name)
        if vars_ is None or not all(settable_before_init(v) for v in vars_):
            raise ScenarioError(file, f"{key} {name}", _not_a_parameter(inst, fmu, name, settable))
        if len(vars_) == 1:
            out.append((vars_[0], _parameter_value(file, f"{key} {name}", vars_[0], value, data_dirs,
                                                   vars_[0].name in files)))
            continue
        if not isinstance(value, list):
            value = [value] * len(vars_)          # one value for every element
        if len(value) != len(vars_):
            raise ScenarioError(file, f"{key} {name}", f"expected one value or a list of {len(vars_)} values, "
                                                       f"got {value!r}")
        out += [(v, _parameter_value(file, f"{key} {name}[{i + 1}]", v, x, data_dirs, v.name in files))
                for i, (v, x) in enumerate(zip(vars_, value))]
    return out


def settable_before_init(var) -> bool:
    """Whether FMI 2 lets a master set ``var`` before initialization: a parameter, an input, or
    an output or local variable (a state) declared with initial="exact" or "approx"."""
    if var.causality in ("parameter", "input"):
        return True
    return (var.causality in ("output", "local") and var.variability != "constant"
            and var.initial in ("exact", "approx"))


def _not_a_parameter(inst: str, fmu: LoadedFmu, name: str, settable: list[str]) -> str:
    """What to say of a name that may not be set: a variable FMI 2 keeps from the master (by its
    causality and initial), else the closest names, the parameters and, apart, the inputs and
    the start values (which may be set too)."""
    import difflib
    known = fmu.lookup(name)
    if known is not None:
        v = next(v for v in known if not settable_before_init(v))
        return (f"{v.name} of {inst} ({fmu.path.name}) has causality = {v.causality!r}, variability = "
                f"{v.variability!r} and initial = {v.initial or 'calculated'!r}: FMI 2 lets a master set a "
                f"parameter, an input, or an output or state with initial = 'exact' or 'approx' only")
    params = [n for n in settable if all(v.causality == "parameter" for v in fmu.lookup(n))]
    inputs = [n for n in settable if all(v.causality == "input" for v in fmu.lookup(n))]
    starts = [n for n in settable if n not in params and n not in inputs]
    close = difflib.get_close_matches(name, settable, n=3, cutoff=0.6)
    text = f"not a parameter of {inst} ({fmu.path.name})"
    text += f"; did you mean {' or '.join(close)}?" if close else ""
    text += f"; its parameters: {', '.join(params) or 'none'}"
    text += f"; its inputs (a start value may be set): {', '.join(inputs)}" if inputs else ""
    return text + (f"; its start values (outputs and states): {', '.join(starts)}" if starts else "")


def _connections(file, texts: list, fmus: dict) -> list[Connection]:
    connections, fed = [], {}
    for i, text in enumerate(texts):
        key = f"[coupling] connections[{i + 1}]"
        ends = split_connection(text) if isinstance(text, str) else None
        if not ends:
            raise ScenarioError(file, key, f"expected \"instance.output -> instance.input\" (a name with a space, "
                                           f"dot or dash in double quotes), got {text!r}")
        src, svars = _variable(file, key, fmus, ends[0], "output")
        dst, dvars = _variable(file, key, fmus, ends[1], "input")
        if len(svars) != len(dvars):
            raise ScenarioError(file, key, f"{ends[0]} has {len(svars)} elements, {ends[1]} has {len(dvars)}")
        if src == dst:
            raise ScenarioError(file, key, "connects an FMU to itself")
        for sv, dv in zip(svars, dvars):
            _same_type(file, key, src, sv, dst, dv)
            if (dst, dv.name) in fed:
                raise ScenarioError(file, key, f"{dst}.{dv.name} is already fed by {fed[(dst, dv.name)]}")
            fed[(dst, dv.name)] = text
        connections.append(Connection(text.strip(), src, dst, svars, dvars))
    return connections


def _same_type(file, key, src: str, sv: Variable, dst: str, dv: Variable) -> None:
    """An output feeds an input of its own type; an Enumeration one of the same items."""
    said = f"{src}.{sv.name} is {sv.type}, {dst}.{dv.name} is {dv.type}"
    if sv.type != dv.type:
        raise ScenarioError(file, key, f"{said}: an output feeds an input of the same type only")
    if sv.type == "Enumeration" and sv.items and dv.items and sv.items != dv.items:
        items = ["; ".join(f"{n} = {x}" for n, x in v.items) for v in (sv, dv)]
        raise ScenarioError(file, key, f"{said} of other items ({items[0]} against {items[1]})")


def _refs(file, ot: dict, key: str, default: list, fmus: dict) -> list[tuple[str, Variable]]:
    """The (instance, variable) pairs an ``[output]`` list names (an instance: all its outputs;
    for harmonics, its Real outputs): any FMI type is recorded, harmonics are of Reals."""
    out = []
    for i, r in enumerate(ot.get(key, default)):
        k = f"[output] {key}[{i + 1}]"
        inst, vars_ = _variable(file, k, fmus, r, None, allow_instance=True)
        if key == "harmonics":
            if not reference_parts(r)[1]:
                vars_ = [v for v in vars_ if v.type == "Real"]
            elif any(v.type != "Real" for v in vars_):
                raise ScenarioError(file, k, f"{r!r} is {vars_[0].type}; harmonics are of Real variables")
        out += [(inst, v) for v in vars_ if (inst, v) not in out]
    return out


def _harmonic_checks(file, harm, orders, frequency, step, duration) -> list[str]:
    """Refuse harmonics that the sampling cannot give (at or above the Nyquist order, or a run
    shorter than one period); warn when the highest has few samples per period."""
    if not harm:
        return []
    per_period = (1.0 / frequency) / step
    highest = max(orders)
    if 2 * highest >= per_period:
        raise ScenarioError(file, "[output] orders", f"harmonic {highest} needs more than {2 * highest} samples per "
                            f"period, the run has {per_period:.6g} (it would alias onto a lower harmonic); "
                            f"ask for orders below {per_period / 2:.6g} or take more steps per period")
    if duration * frequency < 1 - 1e-9:
        raise ScenarioError(file, "[output] harmonics", f"the run lasts {duration * frequency:.3g} periods; "
                            f"harmonics need at least one whole period")
    if per_period / highest < MIN_SAMPLES:
        return [f"harmonic {highest} gets {per_period / highest:.3g} samples per period (fewer than {MIN_SAMPLES}): "
                f"its magnitude and phase will be inaccurate; take more steps per period"]
    return []


def _frequency_parameter(file, ref, fmus, parameters) -> float:
    key = "[time] flap_frequency"
    if not isinstance(ref, str):
        raise ScenarioError(file, key, f"expected \"instance.parameter\", got {ref!r}")
    inst, vars_ = _variable(file, key, fmus, ref, "parameter")
    if len(vars_) != 1 or vars_[0].type != "Real":
        raise ScenarioError(file, key, f"{ref!r} must be a scalar Real parameter")
    if vars_[0].unit not in (None, "Hz", "1/s"):
        raise ScenarioError(file, key, f"{ref!r} is in {vars_[0].unit}, not a frequency in Hz; name the "
                                       f"parameter that sets the fundamental frequency (e.g. kinematics.f)")
    given = {v.name: x for v, x in parameters[inst]}
    f = float(given.get(vars_[0].name, vars_[0].start))
    if not (math.isfinite(f) and f > 0):
        raise ScenarioError(file, key, f"{ref} = {f!r} Hz; expected a positive frequency")
    return f


AUTO_KEYS = ("tolerance", "tolerance_on", "first_steps_per_wingbeat", "max_steps_per_wingbeat")


def _auto_step(file, tt: dict) -> AutoStep | None:
    """``steps_per_wingbeat = "auto"`` and its keys, taken out of ``tt`` (which then holds the first
    refinement's steps); None for a fixed step."""
    per = tt.get("steps_per_wingbeat")
    if per != "auto":
        for k in AUTO_KEYS:
            if k in tt:
                raise ScenarioError(file, f"[time] {k}", 'only with steps_per_wingbeat = "auto"')
        if isinstance(per, str):
            raise ScenarioError(file, "[time] steps_per_wingbeat", f'expected an integer or "auto", got {per!r}')
        return None
    if "tolerance" not in tt:
        raise ScenarioError(file, "[time] tolerance", 'steps_per_wingbeat = "auto" needs a tolerance: the largest '
                            "estimated relative error of a harmonic, for example 1e-3")
    tol = float(_number(file, "[time] tolerance", tt.pop("tolerance"), positive=True))
    if not 1e-9 <= tol < 1.0:
        raise ScenarioError(file, "[time] tolerance", f"{tol!r}: expected a relative error from 1e-9 to below 1")
    first = int(_number(file, "[time] first_steps_per_wingbeat", tt.pop("first_steps_per_wingbeat", 25),
                        positive=True, integer=True))
    largest = int(_number(file, "[time] max_steps_per_wingbeat", tt.pop("max_steps_per_wingbeat", 3200),
                          positive=True, integer=True))
    if first < 4 or largest < 4 * first:
        raise ScenarioError(file, "[time] max_steps_per_wingbeat", f"first {first}, at most {largest} steps per "
                            "period: an estimate needs at least 4 steps and three refinements (first, 2x, 4x)")
    tt["steps_per_wingbeat"] = first
    return AutoStep(tolerance=tol, on=list(tt.pop("tolerance_on", [])), first=first, largest=largest)


def _with_default_experiment(file, tt: dict, fmus: dict[str, LoadedFmu]) -> dict:
    """The [time] table with what it leaves out (start, stop, step) taken from the FMUs'
    DefaultExperiment, as fmpy takes it; FMUs that declare different values make the scenario
    say which (ScenarioError naming them)."""
    fields = (("start", "startTime", ()), ("stop", "stopTime", ("wingbeats",)), ("step", "stepSize", ("steps_per_wingbeat",)))
    out = dict(tt)
    for key, attr, instead in fields:
        if key in tt or any(k in tt for k in instead):
            continue
        given = {}
        for inst, fmu in fmus.items():
            value = getattr(fmu.model_description.defaultExperiment, attr, None) if fmu.model_description.defaultExperiment else None
            if value not in (None, ""):
                given[inst] = float(value)
        if len(set(given.values())) > 1:
            said = ", ".join(f"{inst}: {v:g} s" for inst, v in given.items())
            raise ScenarioError(file, f"[time] {key}", f"the FMUs' DefaultExperiments disagree ({said}): give {key} "
                                                       f"in [time]")
        if given:
            out[key] = next(iter(given.values()))
    return out


def _time(file, tt: dict, fmus, parameters) -> TimeGrid:
    """The ``TimeGrid`` of the [time] table."""
    start = float(_number(file, "[time] start", tt.get("start", 0.0)))
    if "flap_frequency" in tt and "period" in tt:
        raise ScenarioError(file, "[time] period", "give the period or flap_frequency, not both")
    frequency = _frequency_parameter(file, tt["flap_frequency"], fmus, parameters) if "flap_frequency" in tt else None
    if "period" in tt:                 # a periodic system's period itself, when no parameter holds it
        frequency = 1.0 / float(_number(file, "[time] period", tt["period"], positive=True))
    for a, b in (("stop", "wingbeats"), ("step", "steps_per_wingbeat")):
        if (a in tt) == (b in tt):
            raise ScenarioError(file, f"[time] {a}", f"give exactly one of {a} and {b}"
                                + ("" if a in tt else " (no FMU declares it in a DefaultExperiment)"))
    for k in ("wingbeats", "steps_per_wingbeat"):
        if k in tt and frequency is None:
            raise ScenarioError(file, f"[time] {k}", "needs flap_frequency = \"instance.parameter\" or period = "
                                                   "<seconds>")
    period = 1.0 / frequency if frequency else None
    if "step" in tt:
        step, per, step_key = float(_number(file, "[time] step", tt["step"], positive=True)), None, "[time] step"
    else:
        step_key = "[time] steps_per_wingbeat"
        per = _steps_per_period(file, step_key, tt["steps_per_wingbeat"])
        step = period / per
    if "stop" in tt:
        stop, stop_key = float(_number(file, "[time] stop", tt["stop"])), "[time] stop"
    else:
        stop_key = "[time] wingbeats"
        wingbeats = _number(file, stop_key, tt["wingbeats"], positive=True)
        if wingbeats * period / step > MAX_STEPS:
            raise ScenarioError(file, stop_key, f"{wingbeats!r} wingbeats of {period / step:.6g} steps "
                                f"are more than {MAX_STEPS:.0e} steps (hours of stepping, gigabytes of results); "
                                f"run fewer wingbeats")
        stop = start + period * wingbeats
    return time_grid(file, start, stop, step, frequency, step_key, stop_key, per, _shorten(file, tt, fmus, frequency))


def _shorten(file, tt: dict, fmus: dict[str, LoadedFmu], frequency) -> bool:
    """``[time] last_step = "shorten"``: allowed for FMUs that take a step of another size and a run
    without a period (whose grid must divide it)."""
    key = "[time] last_step"
    if "last_step" not in tt:
        return False
    if tt["last_step"] != "shorten":
        raise ScenarioError(file, key, f'expected "shorten" (or no last_step: every step of one size), got {tt["last_step"]!r}')
    if frequency is not None:
        raise ScenarioError(file, key, "a periodic run's steps divide its period: give a whole number of periods")
    fixed = [inst for inst, fmu in fmus.items() if not fmu.model_description.coSimulation.canHandleVariableCommunicationStepSize]
    if fixed:
        raise ScenarioError(file, key, f"{', '.join(fixed)} cannot take a step of another size "
                                       f"(canHandleVariableCommunicationStepSize is false)")
    return True


def _implicit_settings(file, table: dict, fmus: dict[str, LoadedFmu], connections) -> ImplicitSettings:
    key = "[coupling.implicit]"
    st = ImplicitSettings()
    acc = table.get("acceleration", st.acceleration)
    if acc not in ACCELERATIONS:
        raise ScenarioError(file, f"{key} acceleration", f"unknown acceleration {acc!r}; expected one of {', '.join(ACCELERATIONS)}")
    st.acceleration = acc
    for name, positive, integer in (("relaxation", True, False), ("relative_tolerance", False, False),
                                    ("absolute_tolerance", False, False), ("filter", False, False),
                                    ("max_iterations", True, True), ("reuse", False, True)):
        if name in table:
            value = _number(file, f"{key} {name}", table[name], positive=positive, integer=integer)
            if value < 0:
                raise ScenarioError(file, f"{key} {name}", f"expected a value >= 0, got {value!r}")
            setattr(st, name, value)
    if st.relaxation > 1:
        raise ScenarioError(file, f"{key} relaxation", f"expected 0 < relaxation <= 1, got {st.relaxation!r}")
    predictor = table.get("predictor", st.predictor)
    if predictor not in PREDICTORS:
        raise ScenarioError(file, f"{key} predictor", f"expected one of {', '.join(PREDICTORS)}, got {predictor!r}")
    st.predictor = predictor
    on = table.get("on_divergence", st.on_divergence)
    if on not in ("warn", "stop"):
        raise ScenarioError(file, f"{key} on_divergence", f"expected \"warn\" or \"stop\", got {on!r}")
    st.on_divergence = on
    nodes = list(fmus)
    loops = [c for c in strongly_connected_components(nodes, {(c.source, c.target) for c in connections}) if len(c) > 1]
    if not loops:
        raise ScenarioError(file, "[coupling] scheme", "implicit coupling needs a feedback loop among the "
                            "connections; there is none (use gauss-seidel)")
    in_loop = {n for c in loops for n in c}
    for inst in sorted(in_loop, key=nodes.index):
        if not fmus[inst].model_description.coSimulation.canGetAndSetFMUstate:
            raise ScenarioError(file, "[coupling] scheme", f"implicit coupling saves and restores every FMU of "
                                f"the loop, but {inst} ({fmus[inst].path.name}) does not declare canGetAndSetFMUstate")
    if "accelerated" in table:
        refs = table["accelerated"]
        if not isinstance(refs, list) or not refs or not all(isinstance(r, str) for r in refs):
            raise ScenarioError(file, f"{key} accelerated", f"expected a list of \"instance.output\" strings, got {refs!r}")
        fed = {(c.source, v.name) for c in connections if c.source in in_loop and c.target in in_loop
               for v in c.source_vars}
        for i, ref in enumerate(refs):
            inst, vars_ = _variable(file, f"{key} accelerated[{i + 1}]", fmus, ref, "output")
            if any((inst, v.name) not in fed for v in vars_):
                raise ScenarioError(file, f"{key} accelerated[{i + 1}]", f"{ref!r} is not fed from one FMU of "
                                    f"the loop ({', '.join(sorted(in_loop))}) to another")
        st.accelerated = refs
    return st
