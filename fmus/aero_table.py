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
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .spline import PeriodicCubicSpline
from .wing import WingModel, modal_force

HEADER_KEYS = ("form", "period", "description", "source")


MAX_TABLE_BYTES = 256 * 2 ** 20     # a table file larger than this is refused before it is read
MAX_TABLE_ROWS = 2_000_000          # data rows: a wingbeat of 100 instants x 20,000 load points
MAX_INSTANTS = 100_000              # instants of one wingbeat (the spline's size)
MAX_LOAD = 1e7                      # |Q_k| [N/sqrt(kg)] and |F_N| [N]: the hawkmoth's are about 5 and 0.03
KNOWN_COLUMNS = {"wingbeat_fraction", "time", "x", "y", "r", "x_cp", "F_N", "alpha", "beta", "gamma"}


class TableError(ValueError):
    """A malformed table: names the file, the row and the column (by name where it is one of the
    names the reader knows, else by position: a message never quotes what a file holds)."""

    def __init__(self, path, message: str, row: int | None = None, column: str | int | None = None):
        col = "" if column is None else (f", column {column}" if isinstance(column, int) else f", column {column!r}")
        where = (f", row {row}" if row is not None else "") + col
        self.path, self.row, self.column, self.reason = str(path), row, column, message
        super().__init__(f"{path}{where}: {message}")


def column_label(columns: list[str], j: int, known=()) -> str | int:
    """How a message names column ``j``: its name if it is one flapfsi reads, else its number."""
    name = columns[j]
    ours = name in KNOWN_COLUMNS or name in known or (name.startswith("Q[") and name[2:-1].isdigit() and name[-1] == "]")
    return name if ours else j + 1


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


def read_csv_table(path: Path, numeric=None, header_keys=HEADER_KEYS, known=()):
    """A CSV with ``# key: value`` header lines (those in ``header_keys`` are kept; None: all), a
    header row and rows of numbers: ``(header, columns, [(line number, values)])``. Only the
    columns in ``numeric`` (default all) must hold finite numbers; the others read as NaN.
    Problems are TableErrors naming the row and the column; a file that is not a regular file,
    larger than MAX_TABLE_BYTES or of more than MAX_TABLE_ROWS rows is refused."""
    header, columns, rows = CsvHeader(), None, []
    text = _table_text(Path(path))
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
        try:
            cells = [c.strip() for c in next(csv.reader([s]))]
        except csv.Error as exc:            # a field over csv's limit (128 kB), an unclosed quote
            raise TableError(path, f"not a CSV row ({exc})", row=lineno) from None
        if columns is None:
            columns = cells
            continue
        if len(cells) != len(columns):
            raise TableError(path, f"{len(cells)} values, the header has {len(columns)} columns", row=lineno)
        if len(rows) >= MAX_TABLE_ROWS:
            raise TableError(path, f"more than {MAX_TABLE_ROWS:,} data rows (the limit of a table)", row=lineno)
        rows.append((lineno, [_cell(path, c, columns, j, lineno, numeric, known) for j, c in enumerate(cells)]))
    if columns is None or not rows:
        raise TableError(path, "no header row and data rows")
    return header, columns, rows


def _table_text(path: Path) -> str:
    """The file's text, read only if it is a regular file of at most MAX_TABLE_BYTES."""
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise TableError(path, "not a regular file (a folder, device or pipe)")
        if st.st_size > MAX_TABLE_BYTES:
            raise TableError(path, f"{st.st_size / 2 ** 20:.0f} MiB: larger than a table may be "
                             f"({MAX_TABLE_BYTES // 2 ** 20} MiB)")
        with open(path, "rb") as fh:
            data = fh.read(MAX_TABLE_BYTES + 1)
    except OSError as exc:
        raise TableError(path, f"cannot read the file ({exc.strerror or exc})") from None
    if len(data) > MAX_TABLE_BYTES:
        raise TableError(path, f"larger than a table may be ({MAX_TABLE_BYTES // 2 ** 20} MiB)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise TableError(path, "not UTF-8 text", row=line) from None


def _cell(path, text: str, columns, j: int, lineno: int, numeric, known) -> float:
    name = columns[j]
    if numeric is not None and name not in numeric:
        return math.nan
    try:
        v = float(text)
    except ValueError:
        raise TableError(path, "the value is not a number", row=lineno, column=column_label(columns, j, known)) from None
    if not math.isfinite(v):
        raise TableError(path, "the value is not finite", row=lineno, column=column_label(columns, j, known))
    return v


def header_period(path, header: CsvHeader) -> float:
    """The ``# period: T`` line's T: a positive, finite number of seconds."""
    try:
        T = float(header["period"])
    except ValueError:
        T = math.nan
    if not (math.isfinite(T) and T > 0):
        raise TableError(path, "'# period:' must be a positive number of seconds", row=header.lines.get("period"))
    return T


def read_table(path, wing: WingModel) -> AeroTable:
    """Read and check a table; distributed loads are projected on ``wing``'s modes (Eq. 16)."""
    path = Path(path)
    header, columns, rows = read_csv_table(path)
    col = {c: i for i, c in enumerate(columns)}
    for alias, name in (("r", "y"), ("x_cp", "x")):
        if alias in col and name not in col:
            col[name] = col[alias]
    if "period" in header:                  # checked wherever it stands: a nan period is no period
        header_period(path, header)
    if "wingbeat_fraction" in col:
        tname, scale = "wingbeat_fraction", 1.0
    elif "time" in col:
        tname = "time"
        if "period" not in header:
            raise TableError(path, "a 'time' column needs a '# period: T' header line (seconds)", column="time")
        scale = 1.0 / header_period(path, header)
    else:
        raise TableError(path, "missing column: expected 'wingbeat_fraction' or 'time'", column="wingbeat_fraction")
    form = header.get("form") or ("distributed" if "F_N" in col and "x" in col else "modal")
    if form not in ("modal", "distributed"):
        raise TableError(path, "'# form:' must be modal or distributed", row=header.lines.get("form"))
    lines = np.array([r[0] for r in rows])
    data = np.array([r[1] for r in rows])
    frac = data[:, col[tname]] * scale
    instants = _modal_instants if form == "modal" else _distributed_instants
    t_u, Q, F, t_rows = instants(path, wing, columns, col, data, lines, frac, tname)
    if t_u.size > MAX_INSTANTS:
        raise TableError(path, f"{t_u.size:,} instants: at most {MAX_INSTANTS:,} in a wingbeat", column=tname)
    _loads_in_range(path, form, data[:, col["F_N"]] if "F_N" in col else None, Q, lines, t_rows)
    t_u, Q, F = _one_period(path, t_u, Q, F, t_rows, tname)
    return AeroTable(str(path), form, t_u, Q, F, header.get("description", ""))


def _loads_in_range(path, form, F_rows, Q, lines, t_rows) -> None:
    """Every load within MAX_LOAD, as the BET's are within its parameters' ranges: a table cannot
    drive the structure with a load no wing meets (a modal Q of 1e300 gave q = 1.7e295)."""
    why = "more than any flapping wing meets (the hovering hawkmoth's |Q| is about 5 N/sqrt(kg))"
    if F_rows is not None and np.abs(F_rows).max() > MAX_LOAD:
        i = int(np.argmax(np.abs(F_rows)))
        raise TableError(path, f"a load of {abs(F_rows[i]):.3g} N: beyond {MAX_LOAD:g} N, {why}", row=int(lines[i]),
                         column="F_N")
    if np.abs(Q).max() > MAX_LOAD:
        i, k = np.unravel_index(int(np.argmax(np.abs(Q))), Q.shape)
        raise TableError(path, f"a modal force of {abs(Q[i, k]):.3g} N/sqrt(kg): beyond {MAX_LOAD:g}, {why}",
                         row=int(t_rows[i]), column=f"Q[{k + 1}]" if form == "modal" else None)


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
    outside = outside_planform(wing, x, y)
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


def outside_planform(wing: WingModel, x, y) -> np.ndarray:
    """Which points ``(x, y)`` (wing frame, m) lie off the planform: beyond the span by more than
    1e-6 of it, or beyond an edge by more than 1e-3 of the span (panel centroids and CFD elements
    sit on a surface that the outline only approximates)."""
    tol = 1e-6 * wing.span
    off = (y < wing.y_root - tol) | (y > wing.y_tip + tol)
    return off | (x < wing.x_le(y) - tol - 1e-3 * wing.span) | (x > wing.x_te(y) + tol + 1e-3 * wing.span)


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


def table_text(form: str, fractions, columns: dict[str, np.ndarray], description: str) -> str:
    """A table's text (the format ``read_table`` reads): ``columns`` in order after ``wingbeat_fraction``."""
    names = ["wingbeat_fraction"] + list(columns)
    data = np.column_stack([fractions] + [np.asarray(v, dtype=float) for v in columns.values()])
    lines = ["# flapfsi aerodynamic table", f"# form: {form}"]
    lines += [f"# description: {d}" for d in description.splitlines() if d.strip()]
    lines.append(",".join(names))
    lines += [",".join(f"{v:.17g}" for v in row) for row in data]
    return "\n".join(lines) + "\n"
