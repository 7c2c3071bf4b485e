"""Studies of a scenario: the monolithic reference, accuracy, energy balance, harmonic balance."""
from __future__ import annotations

from pathlib import Path

from flapfsi.api.running import Run, _as_run
from flapfsi.api.scenarios import Scenario, _whole
from flapfsi.orchestrator import scenario as _scenario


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
    return _as_run(reference_run(scenario, out, on_progress=on_progress), scenario)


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
