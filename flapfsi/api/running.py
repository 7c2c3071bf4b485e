"""Runs: ``run`` a scenario (in memory or into a folder), and its stability warnings."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flapfsi.api.scenarios import Scenario, load_scenario
from flapfsi.orchestrator import scenario as _scenario
from flapfsi.orchestrator.master import Master
from flapfsi.runs import RunData
from flapfsi.runs import load_run as read_run


class Run(RunData):
    __doc__ = RunData.__doc__

    def plot(self, out=None, physical: bool = False, others=()) -> list[Path]:
        """The figures of ``flapfsi plot`` of this run (docs/figures.md).

        Parameters
        ----------
        out : str or Path, optional
            Folder for the PNGs and the CSVs of their data (default ``<folder>/figures``; a run
            kept in memory needs one).
        physical : bool
            What the wing does instead (``flapfsi plot --physical``): deflection, twist, lift, power.
        others : sequence of Run or paths
            Runs overlaid (this one is the reference responses are normalised by).

        Returns
        -------
        list of Path
            The files written.

        Raises
        ------
        FigureError
            A run kept in memory without ``out``, or a run folder that cannot be read.
        """
        from flapfsi.figures import FigureError, plot_physical, plot_runs
        if out is None and self.folder is None:
            raise FigureError("this run was kept in memory only: give out=FOLDER for its figures")
        runs = [self] + [o if isinstance(o, RunData) else Path(o) for o in others]
        out = Path(out) if out is not None else self.folder / "figures"
        if physical:
            return plot_physical(runs, out, scenarios=[self.scenario] + [
                o.scenario if isinstance(o, RunData) else None for o in others])
        return plot_runs(runs, out)

    def figures(self, others=()) -> dict:
        """The figures of ``flapfsi plot`` as objects, none written.

        Parameters
        ----------
        others : sequence of Run or paths
            Runs overlaid.

        Returns
        -------
        dict
            ``{name: (figure, data)}``: a matplotlib Figure (close it when done) and the columns
            it draws.
        """
        from flapfsi.figures import figures_of, load_run
        return figures_of([load_run(r) for r in (self, *others)])

    def physical_series(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The derived quantities as time series over the last wingbeat: ``(t/T, series)``
        with, as recorded, ``F`` (instants, 3) the force in XYZ [N], ``lift`` and
        ``horizontal`` [N], ``P_aero`` and ``P_inertial`` [W], ``tip`` the tip deflection [m] at
        the tip chord's point that deflects most, ``tip_chord`` (instants, points) [m], ``twist``
        the elastic twist [rad] (docs/conventions.md, "Physical results"); the same arrays the
        summary's physical results and ``flapfsi plot --physical`` come from.

        Raises
        ------
        FigureError
            A run without a whole last wingbeat, or with none of those quantities recorded.
        """
        from flapfsi.figures import physical_series
        return physical_series(self, self.scenario)


def load_run(folder) -> Run:
    """A finished run folder as a `Run`.

    Parameters
    ----------
    folder : str or Path
        Written by `run`, `reference` or ``flapfsi run`` (results.csv, summary.json).

    Returns
    -------
    Run

    Raises
    ------
    OutputError
        A folder without readable results.
    """
    return read_run(folder, Run)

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
        The run folder (results.csv, summary.json); without one nothing is written and the
        run is kept in memory only.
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
        As ``flapfsi run``: what was computed until then is in ``out`` (without ``out``, in
        the error's ``result``, the master's RunResult).
    """
    import dataclasses
    scenario = _as_scenario(scenario)
    if check_stability:
        verdicts = stability_warnings(scenario)
        if verdicts:
            scenario = dataclasses.replace(scenario, warnings=list(scenario.warnings) + verdicts)

    if scenario.auto_step is not None:
        from flapfsi.studies.accuracy import auto_step_run
        return _as_run(auto_step_run(scenario, out, on_warning=on_warning), scenario)
    result = Master(scenario, sections=_sections(scenario)).run(out, on_warning=on_warning, on_progress=on_progress)
    if estimate_error and result.summary.get("harmonics"):
        from flapfsi.orchestrator.outputs import write_atomic
        from flapfsi.orchestrator.recorder import SUMMARY, summary_text
        from flapfsi.studies.accuracy import estimate_errors
        result.summary = {**result.summary, "error_estimate": estimate_errors(scenario, result.summary, out)}
        if out is not None:
            write_atomic(Path(out) / SUMMARY, summary_text(result.summary))
    return _as_run(result, scenario)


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


def _as_run(result, scenario) -> Run:
    """The master's RunResult as a `Run`: read from its folder, or the rows it holds in memory."""
    if result.out_dir is not None:
        run = load_run(result.out_dir)
    else:
        run = Run(["time", *result.columns], result._data, result.summary)
    run.scenario = scenario
    return run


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
    from flapfsi.orchestrator.filecache import KNOWN
    from flapfsi.studies import source_digest
    key = f"{scenario.identity}:{scenario.step!r}:{source_digest(*_ANALYSIS_SOURCES)}"
    verdicts = KNOWN.get("stability verdicts", key)    # the identity names the files' contents
    if verdicts is None:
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
        verdicts = KNOWN.put("stability verdicts", key, _verdicts(modes))
    return list(verdicts)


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
