"""``flapfsi wing ...``: build, show, check, import and plot wing model files."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flapfsi.fmus.aero_table import TableError, read_csv_table
from flapfsi.fmus.wing import WingFileError, WingModel, npz_bytes, wing_problems
from flapfsi.orchestrator.outputs import OutputError, save_figure, write_atomic
from flapfsi.orchestrator.schema import printable
from flapfsi.plotting import pyplot

PAPER_A = {1: (-0.57e-4, -2.0e-4), 2: (-0.42e-4, -0.06e-4)}   # Sec. 3.1, a_1 and a_2 (x, y)
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3}
MASS_UNITS = {"kg": 1.0, "g": 1e-3, "mg": 1e-6}


def describe(wing: WingModel, path: str = "") -> str:
    """What ``flapfsi wing show`` prints: geometry, modes, Eqs. 10-11 beside the paper, I_0."""
    lines = [f"{path or 'wing'}: {wing.name or '(no name)'}"]
    if wing.source:
        lines.append(f"  source: {wing.source}")
    lines += [f"  span {wing.span * 1e3:.4g} mm (Table 1: 54), area {wing.area * 1e6:.4g} mm^2 (867), "
              f"mass {wing.mass * 1e6:.4g} mg (47), mean chord {wing.area / wing.span * 1e3:.4g} mm (15.5)",
              f"  {wing.x.size} nodes, {wing.n_modes} modes",
              "  mode   f_n [Hz]   zeta     a_k (x, y) [1e-4]         paper a_k (x, y)     b_k (x, y) [1e-4]"]
    for k in range(wing.n_modes):
        a, b = wing.a[k] * 1e4, wing.b[k] * 1e4
        paper = PAPER_A.get(k + 1)
        ptxt = f"({paper[0] * 1e4:+.2f}, {paper[1] * 1e4:+.2f})" if paper else ""
        lines.append(f"  {k + 1:>4} {wing.f_n[k]:>10.4g} {wing.zeta[k]:>6.3g}   ({a[0]:+8.3f}, {a[1]:+8.3f})"
                     f"   {ptxt:>20}   ({b[0]:+8.3f}, {b[1]:+8.3f})")
    I0 = wing.inertia_tensor
    lines.append("  I_0 [kg m^2] (Sec. 2.1): " + "; ".join(" ".join(f"{v:+.4e}" for v in row) for row in I0))
    names, px, py = wing.probes()
    lines.append(f"  probes ({'the wing file' + chr(39) + 's' if wing.probe_x is not None else 'default'}): the "
                 f"structure FMU's W[1..{len(names)}] [mm]")
    lines += [f"    W[{i + 1}] {printable(n)}: x = {1e3 * x:.4g} mm, y = {1e3 * y:.4g} mm"
              for i, (n, x, y) in enumerate(zip(names, px, py))]
    return "\n".join(lines)


def _probes(path: Path, length_scale: float) -> dict:
    """A probes CSV (``name,x,y``, in the nodes' length unit): where the structure FMU reports W."""
    try:
        _, header, rows = read_csv_table(path, numeric=["x", "y"], known=("name",))
    except TableError as exc:
        raise WingFileError(str(path), [f"row {exc.row}: {exc.reason}" if exc.row else exc.reason]) from None
    if "x" not in header or "y" not in header:
        raise WingFileError(str(path), ["header: expected columns name,x,y (the probes' positions)"])
    extra = [c for c in header if c not in ("name", "x", "y")]
    if extra:
        raise WingFileError(str(path), [f"header: unknown column {extra[0]!r}; expected name,x,y"])
    names = _text_column(path, "name") if "name" in header else [f"probe {i + 1}" for i in range(len(rows))]
    for i, name in enumerate(names):
        if not name or len(name) > MAX_PROBE_NAME or not name.isprintable():
            raise WingFileError(str(path), [f"row {i + 1}: name: expected a probe name of 1 to {MAX_PROBE_NAME} "
                                            f"printable characters, got {name[:40]!r}"])
        if name in names[:i]:
            raise WingFileError(str(path), [f"row {i + 1}: name: {name!r} names two probes"])
    return {"probe_x": length_scale * np.array([v[header.index("x")] for _, v in rows]),
            "probe_y": length_scale * np.array([v[header.index("y")] for _, v in rows]),
            "probe_names": np.array(names)}


MAX_PROBE_NAME = 64          # characters


def _text_column(path: Path, column: str) -> list[str]:
    """A text column of a CSV that read_csv_table has read (its size bounded, a byte-order mark
    allowed): no field longer than csv's limit, none missing."""
    import csv
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            lines = [line for line in fh if line.strip() and not line.lstrip().startswith("#")]
        return [(row.get(column) or "").strip() for row in csv.DictReader(lines)]
    except (csv.Error, UnicodeDecodeError, OSError) as exc:
        raise WingFileError(str(path), [f"{column}: cannot be read ({exc})"]) from None


def check(path) -> list[str]:
    """Every problem of a wing file, as ``key: what is wrong`` lines (empty when it is fine)."""
    try:
        WingModel.load(path)
    except WingFileError as exc:
        return exc.problems
    return []


def _normalise(phi: np.ndarray, dm: np.ndarray) -> np.ndarray:
    from flapfsi.wings.hawkmoth import mass_normalise
    return mass_normalise(phi, dm)


def _unit(csv_path, meta, key, given, units):
    """The unit of a CSV's lengths or masses: the option, else a '# <key>: <unit>' line; no default."""
    if given is None and key in meta:
        lineno, given = meta.lines[key], meta[key]
        if given not in units:
            raise WingFileError(str(csv_path), [f"row {lineno}: '# {key}: {given}': expected one of {', '.join(units)}"])
    if given is None:
        option = "--" + key.replace("_", "-")
        raise WingFileError(str(csv_path), [f"{key}: not given; say which unit the file uses with {option} "
                                            f"({'|'.join(units)}) or a '# {key}: ...' line"])
    return units[given]


INSECT_SPAN = (1e-3, 0.2)       # m: from the smallest wasps to the largest moths
INSECT_MASS = (1e-9, 1e-3)      # kg: a micrograms to a gram per wing


def plausibility_warnings(wing: WingModel) -> list[str]:
    """What is unusual about a wing for an insect (not an error: robotic wings may be larger)."""
    out = []
    if not INSECT_SPAN[0] <= wing.span <= INSECT_SPAN[1]:
        out.append(f"span {wing.span * 1e3:.4g} mm is outside the range of insect wings "
                   f"({INSECT_SPAN[0] * 1e3:g} to {INSECT_SPAN[1] * 1e3:g} mm): are the lengths in the unit you said?")
    if not INSECT_MASS[0] <= wing.mass <= INSECT_MASS[1]:
        out.append(f"mass {wing.mass * 1e6:.4g} mg is outside the range of insect wings "
                   f"({INSECT_MASS[0] * 1e6:g} to {INSECT_MASS[1] * 1e6:g} mg): are the masses in the unit you said?")
    return out


def _planform(path, L: float):
    """Outline stations ``(y, x_le, x_te)`` from a CSV with those columns, in metres."""
    try:
        pf = np.genfromtxt(path, delimiter=",", names=True)
        return pf["y"] * L, pf["x_le"] * L, pf["x_te"] * L
    except OSError as exc:
        raise WingFileError(str(path), [f"cannot read the planform ({exc.strerror or exc})"]) from None
    except (ValueError, KeyError, TypeError, IndexError):
        raise WingFileError(str(path), ["header: expected columns y,x_le,x_te"]) from None


def _node_extent(x: np.ndarray, y: np.ndarray):
    """An outline from the nodes themselves: their extent along the chord at each station."""
    stations = np.unique(np.round(y, 12))
    if stations.size > 200 or stations.size < 2:
        stations = np.linspace(y.min(), y.max(), 41)
    half = 0.5 * np.min(np.diff(stations)) if stations.size > 1 else 0.0
    py, pxl, pxt = [], [], []
    for s in stations:
        near = np.abs(y - s) <= half + 1e-12
        if near.any():
            py.append(s)
            pxl.append(x[near].min())
            pxt.append(x[near].max())
    return np.array(py), np.array(pxl), np.array(pxt)


def import_csv(csv_path, out, frequencies=None, zeta=None, planform=None, normalise=False,
               length_unit=None, mass_unit=None, name="", probes=None) -> WingModel:
    """A wing file from an FE tool's export of nodes, lumped masses and mode shapes.

    The CSV (docs/wings.md) has a header row ``x,y,dm,phi_1,...,phi_n`` and may carry
    ``# f_n: 59, 75`` and ``# zeta: 0.05, 0.05`` comment lines. ``planform`` is an optional CSV
    ``y,x_le,x_te``; without it the outline is the nodes' extent along the chord at each station.
    """
    csv_path = Path(csv_path)
    try:
        meta, header, rows = read_csv_table(csv_path, header_keys=None)
    except TableError as exc:
        where = f"row {exc.row}: " if exc.row is not None else ""
        column = f" (column {exc.column})" if exc.column else ""
        raise WingFileError(str(csv_path), [f"{where}{exc.reason}{column}"]) from None
    rows = [values for _, values in rows]
    missing = [c for c in ("x", "y", "dm") if c not in header]
    mode_cols = [c for c in header if c.startswith("phi_")]
    if missing or not mode_cols:
        raise WingFileError(str(csv_path), [f"header: missing column(s) {', '.join(missing + ([] if mode_cols else ['phi_1']))}; "
                                            f"expected x,y,dm,phi_1,...,phi_n"])
    expected = [f"phi_{k + 1}" for k in range(len(mode_cols))]
    if mode_cols != expected:
        raise WingFileError(str(csv_path), [f"header: mode columns {','.join(mode_cols)}; expected "
                                            f"{','.join(expected)}, numbered from 1 in order"])
    if len(set(header)) != len(header):
        raise WingFileError(str(csv_path), [f"header: a column appears twice ({','.join(header)})"])
    L = _unit(csv_path, meta, "length_unit", length_unit, LENGTH_UNITS)
    Mu = _unit(csv_path, meta, "mass_unit", mass_unit, MASS_UNITS)
    data = np.array(rows)
    col = {c: data[:, header.index(c)] for c in header}
    x, y, dm = col["x"] * L, col["y"] * L, col["dm"] * Mu
    phi = np.column_stack([col[c] for c in mode_cols]) / math.sqrt(Mu)   # mass-normalised in kg^-1/2

    def listed(key, given):
        if given is not None:
            return np.asarray(given, dtype=float)
        if key in meta:
            lineno, value = meta.lines[key], meta[key]
            try:
                return np.array([float(v) for v in value.replace(",", " ").split()])
            except ValueError:
                raise WingFileError(str(csv_path), [f"row {lineno}: '# {key}:' expects numbers"]) from None
        return None

    f_n = listed("f_n", frequencies)
    if f_n is None:
        raise WingFileError(str(csv_path), ["f_n: no natural frequencies; add a '# f_n: 59, 75' line or --frequencies"])
    z = listed("zeta", zeta)
    z = np.full(phi.shape[1], 0.05) if z is None else (np.full(phi.shape[1], z[0]) if z.size == 1 else z)

    py, pxl, pxt = _planform(planform, L) if planform is not None else _node_extent(x, y)
    if normalise:
        phi = _normalise(phi, dm)
    arrays = dict(planform_y=py, planform_x_le=pxl, planform_x_te=pxt, x=x, y=y, dm=dm, phi=phi,
                  f_n=f_n, zeta=z, name=np.str_(name or csv_path.stem),
                  source=np.str_(f"imported from {csv_path.name}" + (", mass-normalised" if normalise else "")))
    if probes is not None:
        arrays.update(_probes(Path(probes), L))
    problems = wing_problems(arrays)
    if problems:
        hint = "" if normalise else " (--normalise mass-normalises the modes)"
        raise WingFileError(str(csv_path), [p + (hint if p.startswith("phi: not mass") else "") for p in problems])
    wing = WingModel.from_arrays(arrays, origin=str(csv_path))
    out = Path(out)
    if out.is_dir() or out.suffix != ".npz":
        raise WingFileError(str(out), ["--out: expected a file name ending in .npz"])
    try:
        write_atomic(out, npz_bytes(arrays))           # beside it, then renamed: never half a wing file
    except OutputError as exc:
        raise WingFileError(str(out), [f"cannot write the wing file ({exc})"]) from None
    return wing


def plot(wing: WingModel, out, n_strips: int = 20) -> Path:
    """A PNG like Fig. 3: the planform with its blade elements, and each mode shape with its nodal lines."""
    plt = pyplot()
    from matplotlib.tri import Triangulation

    n = wing.n_modes
    fig, axes = plt.subplots(1, n + 1, figsize=(3.2 * (n + 1), 4.2), constrained_layout=True)
    py, xl, xt = wing.planform_y * 1e3, wing.planform_x_le * 1e3, wing.planform_x_te * 1e3
    outline_x = np.r_[xl, xt[::-1], xl[0]]
    outline_y = np.r_[py, py[::-1], py[0]]
    ax = axes[0]
    ax.plot(outline_x, outline_y, "k-", lw=1.2)
    dr = (py[-1] - py[0]) / n_strips
    for i in range(n_strips + 1):
        r = py[0] + i * dr
        ax.plot([np.interp(r, py, xl), np.interp(r, py, xt)], [r, r], color="tab:blue", lw=0.6)
    ax.plot(wing.x * 1e3, wing.y * 1e3, ".", color="0.4", ms=2)
    ax.set_title(f"planform, {n_strips} blade elements")
    # a fine grid inside the outline, coloured by the interpolated mode shapes
    s = np.linspace(0, 1, 25)
    yy = np.linspace(wing.y_root, wing.y_tip, 61)
    Y, S = np.meshgrid(yy, s, indexing="ij")
    X = wing.x_le(Y) + S * wing.chord(Y)
    tri = Triangulation(X.ravel() * 1e3, Y.ravel() * 1e3)
    cx, cy = X.ravel()[tri.triangles].mean(axis=1), Y.ravel()[tri.triangles].mean(axis=1)
    tri.set_mask((cx < wing.x_le(cy) - 1e-9) | (cx > wing.x_te(cy) + 1e-9))
    phi = wing.modes_at(X.ravel(), Y.ravel())
    for k in range(n):
        ax = axes[k + 1]
        v = phi[:, k]
        lim = np.abs(v).max()
        cs = ax.tricontourf(tri, v, levels=21, cmap="RdBu_r", vmin=-lim, vmax=lim)
        ax.tricontour(tri, v, levels=[0.0], colors="k", linewidths=1.0)
        ax.plot(outline_x, outline_y, "k-", lw=0.8)
        ax.set_title(f"mode {k + 1}: {wing.f_n[k]:.4g} Hz")
        fig.colorbar(cs, ax=ax, shrink=0.7, label="phi [kg^-1/2]")
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm] (chord, to the trailing edge)")
        ax.invert_xaxis()
    axes[0].set_ylabel("y [mm] (span)")
    fig.suptitle(wing.name or "wing")
    out = Path(out)
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out

