"""The whole system as an SSP 1.0 archive, and back."""
from __future__ import annotations

from pathlib import Path

from flapfsi.api.scenarios import Scenario, load_scenario
from flapfsi.ssp import MASTERS, contents  # noqa: F401 - the masters an export is for, what it holds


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
    from flapfsi.ssp_export import export_ssp as export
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
    from flapfsi.ssp_import import import_ssp as extract
    return load_scenario(extract(Path(ssp), Path(out), step=step), build_dir=build_dir)
