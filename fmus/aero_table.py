"""Aerodynamic loads from a table of one wingbeat (Sec. 2.2.2): the CFD path of the paper.

A table is a CSV file with ``#`` header lines and one wingbeat of loads, in one of two forms:

modal         ``wingbeat_fraction`` (or ``time`` with ``# period: T``), ``Q[1]`` .. ``Q[n]``,
              optionally ``F_N``: the modal forces themselves.
distributed   ``wingbeat_fraction`` (or ``time``), ``x``, ``y``, ``F_N``: point loads (a strip's
              normal force at its centre of pressure, or the force on a segment at its centroid),
              several rows per instant. They are projected on the wing's modes with Eq. 16,
              ``Q_k = sum F_N phi_k(x, y)``, with the wing's own interpolation of the mode shapes,
              as the BET FMU does. ``r`` and ``x_cp`` are accepted for ``y`` and ``x``.

The instants cover one wingbeat: fractions from 0 to 1, either with a last instant at 1 that
repeats the first, or all below 1 (the first instant then closes the period). Between instants the
modal forces follow a periodic cubic spline; the wingbeat is scaled to the flap frequency.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .spline import PeriodicCubicSpline
from .wing import WingModel, modal_force

HEADER_KEYS = ("form", "period", "description", "source")


class TableError(ValueError):
    """A malformed table: names the file, the row and the column."""

    def __init__(self, path, message: str, row: int | None = None, column: str | None = None):
        where = "".join([f", row {row}" if row is not None else "", f", column {column!r}" if column else ""])
        self.path, self.row, self.column, self.reason = str(path), row, column, message
        super().__init__(f"{path}{where}: {message}")


@dataclass
class AeroTable:
    """One wingbeat of modal forces (after Eq. 16 for a distributed table)."""

    path: str
    form: str
    fractions: np.ndarray       # (n_instants + 1,), 0 .. 1
    Q: np.ndarray               # (n_instants + 1, n_modes), periodic: last row = first row
    F_N: np.ndarray | None      # (n_instants + 1,) or None
    description: str = ""
    _spline: object = field(default=None, repr=False)

    @property
    def n_modes(self) -> int:
        return self.Q.shape[1]

    def at(self, fraction):
        """``(Q, F_N)`` at wingbeat fractions (periodic)."""
        if self._spline is None:
            cols = self.Q if self.F_N is None else np.column_stack([self.Q, self.F_N])
            self._spline = PeriodicCubicSpline(self.fractions, cols)
        v = self._spline(fraction)
        n = self.n_modes
        return v[..., :n], (v[..., n] if self.F_N is not None else np.zeros(np.shape(fraction)))


class CsvHeader(dict):
    """The ``# key: value`` lines of a CSV (key -> value), with ``lines`` (key -> line number)."""

    def __init__(self):
        super().__init__()
        self.lines: dict[str, int] = {}


def read_csv_table(path: Path, numeric=None, header_keys=HEADER_KEYS):
    """A CSV with ``# key: value`` header lines (those in ``header_keys`` are kept; None: all), a
    header row and rows of numbers: ``(header, columns, [(line number, values)])``. Only the
    columns in ``numeric`` (default all) must hold finite numbers; the others read as NaN.
    Problems are TableErrors naming the row and the column."""
    header, columns, rows = CsvHeader(), None, []
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise TableError(path, f"cannot read the file ({getattr(exc, 'strerror', None) or exc})") from None
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            k, sep, v = s[1:].partition(":")
            if sep and (header_keys is None or k.strip() in header_keys):
                header[k.strip()] = v.strip()
                header.lines[k.strip()] = lineno
            continue
        cells = [c.strip() for c in next(csv.reader([s]))]
        if columns is None:
            columns = cells
            continue
        if len(cells) != len(columns):
            raise TableError(path, f"{len(cells)} values, the header has {len(columns)} columns", row=lineno)
        rows.append((lineno, [_cell(path, c, name, lineno, numeric) for c, name in zip(cells, columns)]))
    if columns is None or not rows:
        raise TableError(path, "no header row and data rows")
    return header, columns, rows


def _cell(path, text: str, name: str, lineno: int, numeric) -> float:
    if numeric is not None and name not in numeric:
        return math.nan
    try:
        v = float(text)
    except ValueError:
        raise TableError(path, f"not a number: {text!r}", row=lineno, column=name) from None
    if not math.isfinite(v):
        raise TableError(path, f"{text} is not finite", row=lineno, column=name)
    return v


def read_table(path, wing: WingModel) -> AeroTable:
    """Read and check a table; distributed loads are projected on ``wing``'s modes (Eq. 16)."""
    path = Path(path)
    header, columns, rows = read_csv_table(path)
    col = {c: i for i, c in enumerate(columns)}
    for alias, name in (("r", "y"), ("x_cp", "x")):
        if alias in col and name not in col:
            col[name] = col[alias]
    if "wingbeat_fraction" in col:
        tname, scale = "wingbeat_fraction", 1.0
    elif "time" in col:
        tname = "time"
        try:
            scale = 1.0 / float(header["period"])
        except (KeyError, ValueError):
            raise TableError(path, "a 'time' column needs a '# period: T' header line (seconds)", column="time") from None
    else:
        raise TableError(path, "missing column: expected 'wingbeat_fraction' or 'time'", column="wingbeat_fraction")
    form = header.get("form") or ("distributed" if "F_N" in col and "x" in col else "modal")
    if form not in ("modal", "distributed"):
        raise TableError(path, f"'# form: {form}': expected modal or distributed")
    lines = np.array([r[0] for r in rows])
    data = np.array([r[1] for r in rows])
    frac = data[:, col[tname]] * scale
    instants = _modal_instants if form == "modal" else _distributed_instants
    t_u, Q, F, t_rows = instants(path, wing, columns, col, data, lines, frac, tname)
    t_u, Q, F = _one_period(path, t_u, Q, F, t_rows, tname)
    return AeroTable(str(path), form, t_u, Q, F, header.get("description", ""))


def _modal_instants(path, wing, columns, col, data, lines, frac, tname):
    """A modal table's instants: its Q[k] columns (and F_N) as they are."""
    n = wing.n_modes
    qcols = [f"Q[{k + 1}]" for k in range(n)]
    for c in qcols:
        if c not in col:
            raise TableError(path, f"missing column for mode {c[2:-1]} of the wing ({n} modes)", column=c)
    extra = [c for c in columns if c.startswith("Q[") and c not in qcols]
    if extra:
        raise TableError(path, f"the wing has {n} modes, the table has more", column=extra[0])
    return frac, data[:, [col[c] for c in qcols]], (data[:, col["F_N"]] if "F_N" in col else None), lines


def _distributed_instants(path, wing, columns, col, data, lines, frac, tname):
    """A distributed table's instants: per instant, its point loads projected on the modes (Eq. 16)."""
    for c in ("x", "y", "F_N"):
        if c not in col:
            raise TableError(path, "missing column for distributed loads (x or x_cp, y or r, F_N)", column=c)
    x, y, F_all = data[:, col["x"]], data[:, col["y"]], data[:, col["F_N"]]
    tol = 1e-6 * wing.span
    outside = (y < wing.y_root - tol) | (y > wing.y_tip + tol)
    outside |= (x < wing.x_le(y) - tol - 1e-3 * wing.span) | (x > wing.x_te(y) + tol + 1e-3 * wing.span)
    if outside.any():
        i = int(np.argmax(outside))
        bad = "y" if (y[i] < wing.y_root - tol or y[i] > wing.y_tip + tol) else "x"
        raise TableError(path, f"load at ({x[i]:.6g}, {y[i]:.6g}) m lies outside the wing's planform "
                         f"(span {wing.y_root:.6g} .. {wing.y_tip:.6g} m)", row=int(lines[i]), column=bad)
    back = np.diff(frac) < 0
    if back.any():
        j = int(np.argmax(back)) + 1
        raise TableError(path, "time is not increasing", row=int(lines[j]), column=tname)
    # the rows of one instant are consecutive: Eq. 16 over each run of rows
    t_u, starts = np.unique(frac, return_index=True)
    phi = wing.modes_at(x, y)
    ends = np.r_[starts, frac.size]
    Q = np.array([modal_force(F_all[a:b], phi[a:b]) for a, b in zip(ends[:-1], ends[1:])])
    F = np.add.reduceat(F_all, starts)
    return t_u, Q, F, lines[starts]


def _one_period(path, t_u, Q, F, t_rows, tname):
    """Check that the instants cover one wingbeat, and close the period (the last row = the first)."""
    d = np.diff(t_u)
    if np.any(d <= 0):
        j = int(np.argmax(d <= 0)) + 1
        raise TableError(path, "time is not increasing", row=int(t_rows[j]), column=tname)
    if t_u[0] < -1e-12 or t_u[-1] > 1 + 1e-9 or t_u[0] > 1e-9:
        bad = 0 if (t_u[0] < -1e-12 or t_u[0] > 1e-9) else t_u.size - 1
        raise TableError(path, f"not one wingbeat: instants must run from 0 to 1 wingbeat "
                         f"(found {t_u[0]:.6g} .. {t_u[-1]:.6g})", row=int(t_rows[bad]), column=tname)
    if abs(t_u[-1] - 1.0) <= 1e-9:
        ends = np.r_[Q[0] - Q[-1], [] if F is None else [F[0] - F[-1]]]
        scale_q = np.r_[np.abs(Q).max(axis=0), [] if F is None else [np.abs(F).max()]] + 1e-300
        if np.any(np.abs(ends) > 1e-6 * scale_q):
            k = int(np.argmax(np.abs(ends) / scale_q))
            name = f"Q[{k + 1}]" if k < Q.shape[1] else "F_N"
            raise TableError(path, "not one wingbeat: the instant at fraction 1 must repeat the first "
                             "(or leave it out)", row=int(t_rows[-1]), column=name)
        Q[-1] = Q[0]
        if F is not None:
            F[-1] = F[0]
    else:
        t_u = np.r_[t_u, 1.0]
        Q = np.vstack([Q, Q[:1]])
        if F is not None:
            F = np.r_[F, F[0]]
    if t_u.size < 4:
        raise TableError(path, f"{t_u.size - 1} instants: a periodic spline needs at least 3")
    return t_u, Q, F


def write_table(path, form: str, fractions, columns: dict[str, np.ndarray], description: str) -> Path:
    """Write a table: ``columns`` in order after ``wingbeat_fraction``."""
    path = Path(path)
    names = ["wingbeat_fraction"] + list(columns)
    data = np.column_stack([fractions] + [np.asarray(v, dtype=float) for v in columns.values()])
    lines = ["# flapfsi aerodynamic table", f"# form: {form}"]
    lines += [f"# description: {d}" for d in description.splitlines() if d.strip()]
    lines.append(",".join(names))
    lines += [",".join(f"{v:.17g}" for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")
    return path
