"""flapfsi from Python: load a scenario (a file or a dict), change it, run it, read the run.

    import flapfsi
    sc = flapfsi.load_scenario("scenarios/hover.toml").with_parameters({"aero.rho": 0.6})
    run = flapfsi.run(sc)
    run["structure.q[1]"], run.physical["lift"]["mean_N"]

The same checks and the same typed errors (``ScenarioError``, ``RunError`` ...) as the command
line; nothing here prints or exits.
"""
from __future__ import annotations

import copy
import shutil
import tempfile
from pathlib import Path

import numpy as np

from flapfsi.library import DEFAULT_BUILD, REPO, SCENARIOS, FlapFsiLibrary  # noqa: F401 - REPO, SCENARIOS: API
from flapfsi.orchestrator import scenario as _scenario
from flapfsi.orchestrator.master import Master
from flapfsi.runs import Run, load_run

BUILD = DEFAULT_BUILD                   # where the API builds and finds the built-in FMUs (make fmus's)
MAX_WORKERS = 1024                      # local sweep workers


def _build_root(build_dir) -> Path:
    return Path(build_dir) if build_dir is not None else BUILD


class Scenario(_scenario.Scenario):
    """A checked scenario: its FMUs, parameters, time grid, coupling and outputs.

    Made by `load_scenario`. Every ``with_*`` returns a new scenario, loaded again through every
    check of a scenario file (the same `ScenarioError` for a bad value); the scenario itself
    does not change.

    Attributes
    ----------
    file : Path
        The scenario file (for a dict: the name its relative paths start from).
    title : str
    source : dict
        The tables it was loaded from, as a scenario file writes them.
    step, stop, period : float
        Communication step, stop time and wingbeat period [s].
    """

    def with_parameters(self, parameters: dict) -> Scenario:
        """The scenario with FMU parameters changed.

        Parameters
        ----------
        parameters : dict
            ``{"instance.name": value}``, e.g. ``{"aero.rho": 0.6, "kinematics.alpha0": "50 deg"}``:
            the values a scenario file takes (numbers, ``"<x> deg"``, lists for FMI arrays).

        Returns
        -------
        Scenario
        """
        if not isinstance(parameters, dict):
            raise TypeError(f"expected a dict {{'instance.name': value}}, got {type(parameters).__name__}")
        return self.with_changes(parameters=parameters)

    def __getitem__(self, name: str):
        """A parameter's value as the run gives it (SI units: an angle in radians).

        Parameters
        ----------
        name : str
            ``"instance.parameter"``, e.g. ``sc["aero.rho"]``; an FMI array by element,
            ``sc["structure.zeta[1]"]``.

        Returns
        -------
        float, int, bool or str
        """
        inst, dot, var = str(name).partition(".")
        if not dot or inst not in self.fmus:
            raise KeyError(f"{name!r}: expected <instance>.<parameter> of one of {', '.join(self.fmus)}")
        values = self.parameters_of(inst)
        if var not in values:
            raise KeyError(f"{name!r}: not a parameter of {inst}; its parameters: {', '.join(values)}")
        return values[var]

    def parameters_of(self, instance: str) -> dict:
        """Every parameter of an instance as the run gives it (the FMU's defaults, overridden by
        the scenario's).

        Parameters
        ----------
        instance : str
            An instance of ``[fmus]``, e.g. ``"aero"``.

        Returns
        -------
        dict
            ``{name: value}``, FMI arrays by element.
        """
        from flapfsi.orchestrator.scenario import parameter_values
        if instance not in self.fmus:
            raise KeyError(f"{instance!r}: not an instance; the instances: {', '.join(self.fmus)}")
        return parameter_values(self, instance)

    def __repr__(self) -> str:
        return (f"<Scenario {self.title!r} from {self.file}: {', '.join(self.fmus)}; {self.n_steps} steps of "
                f"{1e3 * self.step:.4g} ms to t = {self.stop:.6g} s, {self.scheme}>")

    def __dir__(self):
        """What a user calls (tab completion): not the loader's bookkeeping."""
        hidden = {"loaded_with", "library_table", "fmu_refs", "sections", "auto_step", "implicit"}
        return sorted(n for n in set(super().__dir__()) if n not in hidden)

    def with_wing(self, wing) -> Scenario:
        """The same scenario on another wing model.

        Parameters
        ----------
        wing : str or Path
            A wing file (.npz, docs/wings.md). The built-in FMUs are built for it (about 1.5 s)
            and reused while it is unchanged.

        Returns
        -------
        Scenario
        """
        return self.with_changes(tables={"wing": {"file": str(Path(wing).resolve())}})

    def with_wingbeats(self, wingbeats: int, steps_per_wingbeat: int | None = None) -> Scenario:
        """The same scenario over another number of wingbeats.

        Parameters
        ----------
        wingbeats : int
            Periods of the flap frequency to run (instead of ``[time] stop`` or ``wingbeats``):
            a short run for a first look, a long one for a converged steady state.
        steps_per_wingbeat : int, optional
            Instead of ``[time] step`` or ``steps_per_wingbeat``.

        Returns
        -------
        Scenario
        """
        data = copy.deepcopy(self.source)
        grid = data.setdefault("time", {})
        grid.pop("stop", None)
        grid["wingbeats"] = wingbeats
        if steps_per_wingbeat is not None:
            grid.pop("step", None)
            grid["steps_per_wingbeat"] = steps_per_wingbeat
        return self._reloaded(data)

    def with_flight(self, up=None, body_mass: float | None = None, source: str | None = None) -> Scenario:
        """The scenario with its ``[flight]`` table changed (what lift and weight support mean).

        Parameters
        ----------
        up : sequence of 3 float, optional
            The vertical in XYZ: lift is ``F . up``.
        body_mass : float, optional
            The body's mass [kg], for the weight support of two wings and the specific power.
        source : str, optional
            Where the mass comes from.

        Returns
        -------
        Scenario
        """
        if up is not None and not isinstance(up, str) and hasattr(up, "__iter__"):
            up = [c.item() if hasattr(c, "item") else c for c in up]       # numpy numbers as Python's
        values = {k: v for k, v in (("up", up),
                                    ("body_mass", body_mass), ("body_mass_source", source)) if v is not None}
        return self.with_changes(tables={"flight": values})

    def _reloaded(self, data: dict) -> Scenario:
        library, data_dirs = self.loaded_with
        out = _scenario.load_scenario(self.file, library, data_dirs=data_dirs, data=data)
        return Scenario(**{name: getattr(out, name) for name in out.__dataclass_fields__})


def load_scenario(source, *, wing=None, base_dir=None, data_dirs=(), build_dir=None) -> Scenario:
    """A scenario from a ``.toml`` file or from a dict of the same tables (docs/scenarios.md).

    Parameters
    ----------
    source : str, Path or dict
        The scenario file, or its tables (``{"fmus": {...}, "time": {...}, ...}``).
    wing : str or Path, optional
        A wing model instead of the scenario's ``[wing] file``.
    base_dir : str or Path, optional
        For a dict: where its relative paths start (default: the current folder).
    data_dirs : sequence of paths
        Folders besides the scenario's own that the files it names may lie in.
    build_dir : str or Path, optional
        Where the built-in FMUs are built and found (default `BUILD`: the source checkout's
        ``build/fmus``, where ``make fmus`` built them, whatever the current folder; for an
        installed flapfsi ``~/.cache/flapfsi/fmus``).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Naming the file, the key and what is wrong, as ``flapfsi run`` prints it.
    """
    import os
    import re
    library = FlapFsiLibrary(_build_root(build_dir))
    if isinstance(source, dict):
        base = Path(base_dir or Path.cwd()).resolve()
        bad = [k for k in _all_keys(source) if not isinstance(k, str)]
        if bad:
            raise _scenario.ScenarioError(base / "scenario.toml", repr(bad[0]), "a key of a scenario's tables must be "
                                          "text, as in a TOML file")
        data = copy.deepcopy(source)
        # The file's name (its runs' default folder) from the title, never its folder: the dict's
        # relative paths start at base_dir, whatever the title says.
        title = data.get("title")
        stem = re.sub(r"[^A-Za-z0-9._ -]+", "_", title).strip(" ._")[:80] if isinstance(title, str) else ""
        path = base / f"{stem or 'scenario'}.toml"
    elif isinstance(source, (str, os.PathLike)):
        path = Path(source)
        data = _scenario.read_toml(path)
    else:
        raise TypeError(f"expected a scenario file (str or Path) or a dict of its tables, got {type(source).__name__}")
    if wing is not None:
        data["wing"] = {**data.get("wing", {}), "file": str(Path(wing).resolve())}
    sc = _scenario.load_scenario(path, library, data_dirs=data_dirs, data=data)
    return Scenario(**{name: getattr(sc, name) for name in sc.__dataclass_fields__})


def _whole(name: str, value, lo: int, hi: int) -> int:
    """An argument that must be a whole number from lo to hi, or a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{name} = {value!r}: expected a whole number from {lo} to {hi}")
    return int(value)


def _all_keys(tables):
    """Every key of nested tables (dicts inside dicts and lists)."""
    if isinstance(tables, dict):
        for key, value in tables.items():
            yield key
            yield from _all_keys(value)
    elif isinstance(tables, list):
        for value in tables:
            yield from _all_keys(value)


def run(scenario: Scenario | str | Path | dict, out=None, *, check_stability: bool = False, estimate_error: bool = False,
        on_warning=None, on_progress=None) -> Run:
    """Run a scenario; its physical results are in the summary.

    Parameters
    ----------
    scenario : Scenario, str, Path or dict
        From `load_scenario`, or what it takes (a scenario file, a dict of its tables), loaded
        with its defaults. A scenario with ``steps_per_wingbeat = "auto"`` is refined until its
        estimated error is below its tolerance; the summary's ``auto_step`` says what was chosen.
    out : str or Path, optional
        The run folder (results.csv, summary.json); without one the run is made in a temporary
        folder and kept in memory only.
    check_stability : bool
        First the Floquet check of ``flapfsi run`` (`stability_warnings`, worked out once per
        scenario): its verdicts join the summary's warnings.
    estimate_error : bool
        Then the run again at 1/2 and 1/4 of its step: each harmonic's estimated error
        (Richardson, observed order) joins the summary as ``error_estimate``.
    on_warning, on_progress : callable, optional
        ``on_warning(text)`` for each warning as it happens; ``on_progress(done, total)`` steps.

    Returns
    -------
    Run

    Raises
    ------
    RunError, RunInterrupted, RunDiverged, StepNotFound
        As ``flapfsi run``: what was computed until then is in ``out`` (without ``out``, in the
        temporary folder the message names, which is then kept).
    """
    import dataclasses
    scenario = _as_scenario(scenario)
    if check_stability:
        verdicts = stability_warnings(scenario)
        if verdicts:
            scenario = dataclasses.replace(scenario, warnings=list(scenario.warnings) + verdicts)

    def work(folder: Path) -> None:
        if scenario.auto_step is not None:
            from flapfsi.studies.accuracy import auto_step_run
            auto_step_run(scenario, folder, on_warning=on_warning)
            return
        summary = Master(scenario, sections=_sections(scenario)).run(folder, on_warning=on_warning,
                                                                      on_progress=on_progress).summary
        if estimate_error and summary.get("harmonics"):
            from flapfsi.orchestrator.outputs import write_atomic
            from flapfsi.orchestrator.recorder import SUMMARY, summary_text
            from flapfsi.studies.accuracy import estimate_errors
            summary = {**summary, "error_estimate": estimate_errors(scenario, summary, folder)}
            write_atomic(folder / SUMMARY, summary_text(summary))
    result = _in_folder(out, work)
    result.scenario = scenario
    return result


def _as_scenario(scenario) -> Scenario:
    """A Scenario as it is; a path or a dict of tables loaded as `load_scenario` loads them."""
    import os
    if isinstance(scenario, _scenario.Scenario):
        return scenario
    if isinstance(scenario, (str, os.PathLike, dict)):
        return load_scenario(scenario)
    raise TypeError(f"expected a Scenario (from flapfsi.load_scenario), a scenario file or a dict of its "
                    f"tables, got {type(scenario).__name__}")


def _sections(scenario) -> list:
    from flapfsi.physical import for_scenario
    section = for_scenario(scenario)
    return [section] if section is not None else []


def _in_folder(out, work) -> Run:
    """``work(folder)`` writes a run into ``out``, or into a temporary folder that is read into
    memory and removed (kept, and named by the error, if ``work`` fails)."""
    if out is not None:
        work(Path(out))
        return load_run(out)
    tmp = Path(tempfile.mkdtemp(prefix="flapfsi_run_"))
    try:
        work(tmp)
    except Exception as exc:
        if str(tmp) not in str(exc):         # a RunError names it; anything else (a callback's own error) is told
            exc.add_note(f"flapfsi: what the run computed until then is kept in {tmp}")
        raise
    result = load_run(tmp)
    result._loaded = result._data        # read into memory before the folder goes
    shutil.rmtree(tmp, ignore_errors=True)
    result.folder = None
    return result


_STABILITY: dict[str, list[str]] = {}      # scenario identity -> its verdicts (the Floquet analysis, once)
_ANALYSIS_SOURCES = ("analysis.py", "model.py", "reference.py")      # in flapfsi/studies/


def stability_warnings(scenario: Scenario) -> list[str]:
    """The Floquet verdicts of the modes of a one-way scenario that are not stable.

    Worked out once per scenario identity, and kept beside the built FMUs (``build/stability``)
    while the scenario, its files and the analysis are unchanged: a script that runs the same
    scenario in a loop, or ``flapfsi run`` run again, pays the analysis (about 0.8 s for hover,
    most of it importing SciPy) once.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    list of str
        One line per mode that is not stable; none for a stable or a not one-way scenario.
    """
    from flapfsi.studies import source_digest
    key = f"{scenario.identity}:{scenario.step!r}:{source_digest(*_ANALYSIS_SOURCES)}"
    if key not in _STABILITY:
        from flapfsi.studies.reference import NotOneWayScenario, one_way_model
        try:
            model = one_way_model(scenario)
        except NotOneWayScenario:
            return []
        stored = _stability_file(scenario, key)
        modes = _read_floquet(stored, key, model.wing.n_modes)
        if modes is None:
            from flapfsi.studies.analysis import floquet
            modes = [{k: f[k] for k in ("mode", "multipliers", "mean_stiffness")} for f in floquet(model)]
            _write_floquet(stored, key, modes)
        if len(_STABILITY) >= 64:
            _STABILITY.clear()
        _STABILITY[key] = _verdicts(modes)
    return list(_STABILITY[key])


def _verdicts(modes: list[dict]) -> list[str]:
    """The lines of the modes that are not stable, worked out from their multipliers (a stored
    file holds numbers, never text that is printed)."""
    from flapfsi.studies.analysis import verdict
    out = []
    for f in modes:
        mu = np.array([complex(re, im) for re, im in f["multipliers"]])
        said = verdict(mu, f["mean_stiffness"])
        if said != "stable":
            out.append(f"mode {f['mode']}: {said} (max |Floquet multiplier| {float(np.abs(mu).max()):.3f}); "
                       f"see flapfsi analyze")
    return out


def _stability_file(scenario, key: str) -> Path | None:
    import hashlib
    library = scenario.loaded_with[0]
    root = getattr(library, "build_root", None)
    if root is None:
        return None
    return Path(root).parent / "stability" / f"{hashlib.sha256(key.encode()).hexdigest()[:24]}.json"


def _read_floquet(path: Path | None, key: str, n_modes: int) -> list[dict] | None:
    """The stored Floquet results, if the file is ours, whole and of every mode (each with its
    finite multipliers); None (work them out again) otherwise: a file edited to hide a mode, or
    to say anything else than numbers, is not believed."""
    import json
    import math
    if path is None:
        return None
    try:
        with open(path, "rb") as fh:
            data = json.loads(fh.read(1 << 20))
    except (OSError, ValueError):
        return None
    modes = data.get("modes") if isinstance(data, dict) and data.get("key") == key else None
    if not isinstance(modes, list) or [m.get("mode") if isinstance(m, dict) else None for m in modes] != list(
            range(1, n_modes + 1)):
        return None
    number = lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)   # noqa: E731
    for m in modes:
        mu = m.get("multipliers")
        if (set(m) != {"mode", "multipliers", "mean_stiffness"} or not number(m["mean_stiffness"])
                or not isinstance(mu, list) or not 1 <= len(mu) <= 8
                or not all(isinstance(z, list) and len(z) == 2 and all(number(c) for c in z) for z in mu)):
            return None
    return modes


def _write_floquet(path: Path | None, key: str, modes: list[dict]) -> None:
    import json

    from flapfsi.orchestrator.outputs import OutputError, write_atomic
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"key": key, "modes": modes}))
    except (OSError, OutputError):
        pass                          # a read-only build folder: work them out again next time


class SweepTable:
    """A sweep's results: one row per case (``rows``, dicts of the results.csv columns, numbers as
    floats), the ``counts`` of the run (cases, done, failed, skipped, wall_time_s, interrupted),
    its ``folder``, and whether it ``compared`` a second model (Fig. 9: flapfsi.sweeps.sweep_plot)."""

    def __init__(self, folder: Path, counts: dict, compared: bool = False):
        import csv
        self.folder, self.counts, self.compared = Path(folder), counts, compared
        with open(self.folder / "results.csv", newline="") as fh:
            self.rows = [{k: _number(v) for k, v in row.items()} for row in csv.DictReader(fh)]

    def column(self, name: str) -> list:
        """One column of results.csv over the cases (None where a case has no value).

        Parameters
        ----------
        name : str
            E.g. ``"lift_mean_N"``, ``"structure.q[2]|3w|mag"``, ``"param:kinematics.alpha0"``.

        Returns
        -------
        list
        """
        return [row.get(name) for row in self.rows]

    def to_pandas(self):
        """results.csv as a ``pandas.DataFrame`` (pandas must be installed).

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd
        return pd.read_csv(self.folder / "results.csv")

    def __len__(self) -> int:
        return len(self.rows)

    def __repr__(self) -> str:
        c = self.counts
        return (f"<SweepTable {self.folder}: {len(self.rows)} rows; {c.get('done', '?')} done, "
                f"{c.get('failed', '?')} failed, {c.get('skipped', '?')} skipped of {c.get('cases', '?')} cases>")


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None if text == "" else text


def sweep(sweep_file, out, *, workers: int | None = None, scheduler: str | None = None, restart: bool = False,
          retry_failed: bool = True, build_dir=None, progress=None, announce=None, base_dir=None) -> SweepTable:
    """Run a sweep on Dask (docs/sweeps.md).

    Each case's row holds its parameters (the numbers the run uses: angles in radians; the base
    case, which varies nothing, the base scenario's), harmonics and physical results (with the
    base scenario's ``[flight]``). Finished cases in ``out`` are kept, so the same call goes on
    after an interruption. Dask pays when the cases outweigh starting its cluster (a few seconds
    for a local one): for a handful of short cases, a loop of `run` is faster.

    Parameters
    ----------
    sweep_file : str, Path or dict
        The sweep .toml (its base scenario, parameters and mode), or its tables as a dict
        (``{"base": "hover.toml", "sweep": {"mode": ..., "parameters": {...}}}``), written into
        ``out`` as ``sweep.toml``.
    out : str or Path
        The sweep folder: results.csv, sweep.json, a folder per case.
    workers : int, optional
        Worker processes of a local cluster (default: the cores).
    scheduler : str, optional
        Address of a running Dask scheduler instead, e.g. ``"tcp://10.0.0.5:8786"``.
    restart : bool
        Discard the finished cases of a different study found in ``out``.
    retry_failed : bool
        Run again the cases that failed before.
    build_dir : str or Path, optional
        Where the built-in FMUs are (default `BUILD`).
    progress : callable, optional
        ``progress(counts, elapsed_s, left_s)`` as cases finish.
    announce : callable, optional
        ``announce(text)`` for what the sweep says before it starts (the cluster's address).
    base_dir : str or Path, optional
        For a dict: where its relative paths (``base``, ``compare``, files) start (default: the
        current folder).

    Returns
    -------
    SweepTable
        ``counts["interrupted"]`` is set for an interrupted sweep (every finished case kept).

    Raises
    ------
    ScenarioError
        A bad sweep file or base scenario.
    SchedulerError
        A scheduler that does not answer.
    """
    from flapfsi.flight import flight_problems
    from flapfsi.orchestrator.sweep import load_sweep, run_sweep
    from flapfsi.sweeps import WingMetrics
    if isinstance(sweep_file, dict):
        sweep_file = _sweep_file_of(sweep_file, Path(out), Path(base_dir or Path.cwd()))
    if workers is not None:
        _whole("workers", workers, 1, MAX_WORKERS)
    sw = load_sweep(sweep_file)
    flight = _scenario.read_toml(sw.base).get("flight", {})
    for key, msg in flight_problems(flight if isinstance(flight, dict) else {"up": flight}):
        raise _scenario.ScenarioError(sw.base, f"[flight] {key}", msg)
    library = FlapFsiLibrary(_build_root(build_dir))
    counts = run_sweep(sw, Path(out), library, workers=workers, scheduler=scheduler, progress=progress,
                       retry_failed=retry_failed, restart=restart, case_metrics=WingMetrics(flight),
                       announce=announce)
    return SweepTable(Path(out), counts, compared=sw.compare is not None)


def _sweep_file_of(tables: dict, out: Path, base_dir: Path) -> Path:
    """A sweep given as a dict, written as ``<out>/sweep.toml`` with its relative paths made
    absolute from ``base_dir`` (the file is the study's record, as a sweep file is)."""
    import tomli_w

    from flapfsi.orchestrator.outputs import make_folder, write_atomic
    data = copy.deepcopy(tables)
    for key in ("base", "compare"):
        if isinstance(data.get(key), str):
            data[key] = str((base_dir / data[key]).resolve())
    params = (data.get("sweep") or {}).get("parameters") if isinstance(data.get("sweep"), dict) else None
    for spec in (params or {}).values():
        if isinstance(spec, list):
            spec[:] = [str((base_dir / v).resolve()) if isinstance(v, str) and (base_dir / v).is_file() else v
                       for v in spec]
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError) as exc:
        raise _scenario.ScenarioError(out / "sweep.toml", "(dict)", f"not a sweep's tables: {exc}") from None
    make_folder(out)
    write_atomic(out / "sweep.toml", text)
    return out / "sweep.toml"


# --- references and studies -----------------------------------------------------------------

def reference(scenario: Scenario, out=None, *, on_progress=None) -> Run:
    """The monolithic solution of a one-way (or two-way BET) scenario's equations, no FMI:
    the same results and summary as `run` writes (``flapfsi reference``).

    Parameters
    ----------
    scenario : Scenario
        Built-in kinematics, BET and structure FMUs wired as the paper's system.
    out : str or Path, optional
        The run folder; without one the result is kept in memory only.
    on_progress : callable, optional
        ``on_progress(done, total)`` after each wingbeat.

    Returns
    -------
    Run

    Raises
    ------
    NotOneWayScenario
        The scenario is not that wiring.
    RunInterrupted
        SIGINT/SIGTERM: the wingbeats solved until then are in ``out``.
    """
    from flapfsi.studies.reference import reference_run
    result = _in_folder(out, lambda folder: reference_run(scenario, folder, on_progress=on_progress))
    result.scenario = scenario
    return result


class Study:
    """A refinement study: its ``rows`` (one dict per step count and setting), and the ``table``
    (Markdown) and ``figure`` (PNG) written when it was given a folder."""

    def __init__(self, rows, table: Path | None = None, figure: Path | None = None):
        self.rows, self.table, self.figure = rows, table, figure

    def __repr__(self) -> str:
        return f"<Study: {len(self.rows)} rows{f' in {self.table.parent}' if self.table else ''}>"


def accuracy(scenario: Scenario, steps=(25, 50, 100, 200, 400, 800), input_orders=(0, 1, 2), out=None, *,
             on_progress=None) -> Study:
    """Co-simulation against the monolithic solution at each number of steps per wingbeat
    (``flapfsi accuracy``): the worst relative error of the modal harmonics and its observed order.

    Parameters
    ----------
    scenario : Scenario
    steps : sequence of int
        Steps per wingbeat, each at least 7 (the 3ω harmonic needs more than 6).
    input_orders : sequence of int
        The structure's ``input_order`` values compared: 0 held, 1 linear, 2 quadratic in time.
    out : str or Path, optional
        Folder for accuracy.md and accuracy.png.
    on_progress : callable, optional
        ``on_progress(done, total)`` after the reference and after each co-simulation.

    Returns
    -------
    Study

    Raises
    ------
    RunInterrupted
        With the finished refinements in its ``rows``.
    """
    from flapfsi.studies.accuracy import convergence_study, write_study
    rows = convergence_study(scenario, steps=list(steps), input_orders=list(input_orders), on_progress=on_progress)
    if out is None:
        return Study(rows)
    return Study(rows, *write_study(rows, Path(out), f"{Path(scenario.file).name}: co-simulation against the "
                                                      "monolithic solution"))


def energy_balance(scenarios, steps=(50, 100, 200, 400), out=None, *, on_progress=None) -> Study:
    """The modes' energy balance at each number of steps per wingbeat (``flapfsi accuracy --energy``).

    Over the last wingbeat: the mean power of the forcing into the modes against their mean
    dissipation, their relative difference (zero for the exact solution) and its observed order.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
    steps : sequence of int
        Steps per wingbeat.
    out : str or Path, optional
        Folder for energy_balance.md and energy_balance.png.
    on_progress : callable, optional
        ``on_progress(done, total)`` after each step count, scenario by scenario.

    Returns
    -------
    Study
        ``rows`` is ``{title: [row, ...]}``.
    """
    from flapfsi.studies.accuracy import energy_balance_study, write_energy_study
    scenarios = [scenarios] if isinstance(scenarios, _scenario.Scenario) else list(scenarios)
    rows = {sc.title: energy_balance_study(sc, list(steps), on_progress=on_progress) for sc in scenarios}
    return Study(rows) if out is None else Study(rows, *write_energy_study(rows, Path(out)))


def analyze(scenario: Scenario, harmonics: int = 5) -> dict:
    """Harmonic balance and Floquet stability of a one-way scenario's Eq. 18 (``flapfsi analyze``).

    Parameters
    ----------
    scenario : Scenario
    harmonics : int
        Harmonics in the balance.

    Returns
    -------
    dict
        Per mode the balance's harmonics against the time-domain steady state and their
        convergence in the number of harmonics; ``floquet``: each mode's multipliers and verdict.

    Raises
    ------
    NotOneWayScenario
    """
    from flapfsi.studies.report import analyze as harmonic_balance
    return harmonic_balance(scenario, _whole("harmonics", harmonics, 1, 50))


# --- FMUs, wings, SSP -----------------------------------------------------------------------

def build_fmus(wing=None, out=None, *, table=None, kinematics_table=None) -> dict[str, Path]:
    """Build the kinematics, BET, table and structure FMUs for a wing model (``flapfsi build``).

    Parameters
    ----------
    wing : str or Path, optional
        The wing file (default: the shipped hawkmoth wing).
    out : str or Path, optional
        Folder for the .fmu files (default `BUILD`).
    table : str or Path, optional
        An aerodynamic table shipped in the table FMU as its default.
    kinematics_table : str or Path, optional
        A kinematics table shipped in the kinematics driver (used when its ``table`` parameter
        is empty).

    Returns
    -------
    dict
        ``{role: path of the .fmu}``.
    """
    from flapfsi.fmus.build import build_fmus as build
    from flapfsi.library import DEFAULT_WING, default_table
    from flapfsi.orchestrator.outputs import make_folder
    wing = Path(wing) if wing is not None else DEFAULT_WING
    return build(wing, make_folder(_build_root(out)),
                 table=Path(table) if table is not None else default_table(wing),
                 kinematics_table=Path(kinematics_table) if kinematics_table is not None else None)


def load_wing(path):
    """Read a wing model file.

    Parameters
    ----------
    path : str or Path
        A wing .npz (docs/wings.md).

    Returns
    -------
    flapfsi.fmus.wing.WingModel
        Planform, nodes, lumped masses ``dm``, mode shapes ``phi``, ``f_n``, ``zeta``, ``span``,
        ``mass``.

    Raises
    ------
    WingFileError
        Every problem of a bad file.
    """
    from flapfsi.fmus.wing import WingModel
    return WingModel.load(path)


def save_wing(wing, path) -> Path:
    """Write a wing model to a wing file, whole or not at all.

    Parameters
    ----------
    wing : flapfsi.fmus.wing.WingModel
        E.g. a changed copy: ``dataclasses.replace(wing, f_n=[59.0, 80.0])``.
    path : str or Path
        The .npz to write.

    Returns
    -------
    Path

    Raises
    ------
    WingFileError
        The wing is not valid (every check of a wing file, before it is written).
    """
    import io

    from flapfsi.fmus.wing import WingModel
    from flapfsi.orchestrator.outputs import write_atomic
    if not isinstance(wing, WingModel):
        raise TypeError(f"expected a wing model (from load_wing, build_wing or import_wing), got {type(wing).__name__}")
    data = wing.to_bytes()
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:     # every check of a wing file, before it is one
        WingModel.from_arrays({k: npz[k] for k in npz.files}, str(path))
    write_atomic(Path(path), data)
    return Path(path)


class WingCheck:
    """What `check_wing` found: ``problems`` (the file cannot be used), ``warnings`` (unusual for
    an insect), and the ``wing`` where it loads."""

    def __init__(self, problems: list[str], warnings: list[str], wing=None):
        self.problems, self.warnings, self.wing = problems, warnings, wing

    @property
    def ok(self) -> bool:
        return not self.problems


def check_wing(path) -> WingCheck:
    """Every problem of a wing file, and what is implausible about it for an insect.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    WingCheck
    """
    from flapfsi.wings import tools
    problems = tools.check(path)
    if problems:
        return WingCheck(problems, [])
    wing = load_wing(path)
    return WingCheck([], tools.plausibility_warnings(wing), wing)


def build_wing(n_modes: int = 2, out=None, *, adjust_frequencies: bool = True, mesh_cells=(31, 10)):
    """The paper's hawkmoth plate model (Kirchhoff plate, scikit-fem; docs/wings.md).

    Parameters
    ----------
    n_modes : int
        Modes kept: bending, torsion, then the next by frequency.
    out : str or Path, optional
        The .npz to write.
    adjust_frequencies : bool
        Set the first two to the paper's 59 and 75 Hz.
    mesh_cells : (int, int)
        Cells along the span and the chord.

    Returns
    -------
    flapfsi.fmus.wing.WingModel
    """
    from flapfsi.orchestrator.outputs import write_atomic
    from flapfsi.wings.hawkmoth import build_hawkmoth_wing
    if isinstance(mesh_cells, (str, bytes)) or not hasattr(mesh_cells, "__len__") or len(mesh_cells) != 2:
        raise ValueError(f"mesh_cells = {mesh_cells!r}: expected two whole numbers, (span, chord) cells")
    cells = (_whole("mesh_cells[0] (span)", mesh_cells[0], 2, 200), _whole("mesh_cells[1] (chord)", mesh_cells[1], 2, 200))
    wing = build_hawkmoth_wing(_whole("n_modes", n_modes, 1, 20), adjust_frequencies=adjust_frequencies, mesh_cells=cells)
    if out is not None:
        write_atomic(Path(out), wing.to_bytes())
    return wing


def import_wing(csv, out, *, frequencies=None, zeta=None, planform=None, normalise: bool = False,
                length_unit: str | None = None, mass_unit: str | None = None, name: str = "", probes=None):
    """A wing file from an FE tool's export of nodes, lumped masses and mode shapes.

    Parameters
    ----------
    csv : str or Path
        Columns ``x,y,dm,phi_1,...,phi_n`` (docs/wings.md); may carry ``# f_n:``, ``# zeta:``,
        ``# length_unit:`` and ``# mass_unit:`` lines.
    out : str or Path
        The wing .npz to write.
    frequencies, zeta : sequence of float, optional
        Natural frequencies [Hz] and modal damping ratios, where the CSV gives none.
    planform : str or Path, optional
        CSV ``y,x_le,x_te`` (default: the nodes' extent).
    normalise : bool
        Mass-normalise the modes against ``dm``.
    length_unit, mass_unit : str, optional
        ``"m"``/``"mm"`` and ``"kg"``/``"g"``/``"mg"``, unless the file says.
    name : str
        Stored in the wing file.
    probes : str or Path, optional
        CSV ``name,x,y`` of where the structure FMU reports the deflection.

    Returns
    -------
    WingModel

    Raises
    ------
    WingFileError
        Every problem of the input, by row and column.
    """
    from flapfsi.wings import tools
    return tools.import_csv(csv, out, frequencies=frequencies, zeta=zeta, planform=planform, normalise=normalise,
                            length_unit=length_unit, mass_unit=mass_unit, name=name, probes=probes)


def export_ssp(scenario: Scenario, out, master: str = "flapfsi", on_note=None) -> Path:
    """The scenario as an SSP 1.0 archive for the master that will run it (``flapfsi ssp export``,
    docs/ssp.md).

    Parameters
    ----------
    scenario : Scenario
    out : str or Path
        The .ssp to write: its FMUs, wiring, parameters and step, validated against the SSP 1.0
        schemas.
    master : str
        ``"flapfsi"`` (the scenario as it is), or ``"libcosim"``, ``"ecos"``, ``"fmpy"``,
        ``"omsimulator"``: the scenario's Jacobi variant (inputs at the step's start, what those
        masters do), tables inside the FMUs that read them, Booleans as that master reads them.
    on_note : callable, optional
        ``on_note(text)`` for what a user of that master must know (how to call it; that a
        Gauss-Seidel scenario's results will differ there, and how to avoid it).

    Returns
    -------
    Path

    Raises
    ------
    SspError
        The archive written does not validate (the first schema errors named).
    """
    from flapfsi.ssp import SspError, schema_errors
    from flapfsi.ssp import export_ssp as export
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    path = export(scenario, Path(out), master=master, on_note=on_note)
    errors = schema_errors(path)
    if errors:
        raise SspError(path, "SSP 1.0 schemas", "the archive written does not validate: " + "; ".join(errors[:5]))
    return path


def import_ssp(ssp, out, *, step: float | None = None, build_dir=None) -> Scenario:
    """The scenario of an SSP archive (``flapfsi ssp import``).

    Parameters
    ----------
    ssp : str or Path
        The .ssp archive (read as untrusted: sizes and paths checked).
    out : str or Path
        The scenario .toml to write; the FMUs are extracted beside it in ``<out stem>_fmus``.
    step : float, optional
        Communication step [s], where the SSP gives none.
    build_dir : str or Path, optional
        Where the built-in FMUs are (default `BUILD`).

    Returns
    -------
    Scenario

    Raises
    ------
    SspError
    """
    from flapfsi.ssp import import_ssp as extract
    return load_scenario(extract(Path(ssp), Path(out), step=step), build_dir=build_dir)
