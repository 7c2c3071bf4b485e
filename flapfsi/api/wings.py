"""Wings and the built-in FMUs: build, load, save, check, import a wing model."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flapfsi.api.scenarios import _build_root, _whole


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
