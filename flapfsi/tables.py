"""``flapfsi table ...`` and ``flapfsi compare``: make aerodynamic tables and compare runs."""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flapfsi.fmus.aero_models import BetModel
from flapfsi.fmus.aero_table import (
    MAX_INSTANTS,
    MAX_TABLE_ROWS,
    TableError,
    header_period,
    outside_planform,
    read_csv_table,
    read_table,
    table_text,
)
from flapfsi.fmus.wing import WingModel
from flapfsi.orchestrator.harmonics import as_complex, harmonics, last_period_window
from flapfsi.orchestrator.outputs import check_output_path, write_atomic


def write_table(path, form: str, fractions, columns: dict[str, np.ndarray], description: str) -> Path:
    """Write a table (fmus.aero_table.table_text) beside ``path`` and rename it into place."""
    return write_atomic(Path(path), table_text(form, fractions, columns, description))


# Table 4 of the paper: CFD modal forces of the hovering hawkmoth, magnitude and phase (rad).
PAPER_TABLE4_CFD = {1: {1: (2.84, -0.04), 3: (0.69, 1.6)}, 2: {1: (1.91, 3.03), 3: (0.35, 4.23)}}


def paper_table(out, instants: int = 200) -> Path:
    """A modal table synthesised from Table 4's CFD harmonics (omega and 3 omega only)."""
    frac = np.arange(instants) / instants
    cols = {}
    for k, h in PAPER_TABLE4_CFD.items():
        cols[f"Q[{k}]"] = sum(m * np.cos(2 * math.pi * n * frac + p) for n, (m, p) in h.items())
    return write_table(out, "modal", frac, cols, description=(
        "Modal forces Q_1, Q_2 [N/sqrt(kg)] rebuilt from Table 4 of Jankauski et al. (2019), CFD column:\n"
        "|Q_1| 2.84 at w (phase -0.04 rad), 0.69 at 3w (1.6 rad); |Q_2| 1.91 at w (3.03), 0.35 at 3w (4.23).\n"
        "What it is: the two harmonics the paper tabulates, Q_k(t) = sum |X_n| cos(n w t + phase_n), t = fraction/f.\n"
        "What it is not: the CFD time history (no mean, no higher harmonics, no F_N), nor forces on our\n"
        "wing's modes: the paper's mode shapes, signs and phase origin (t = 0) are its own, not ours."))


def _run_inputs(run_dir: Path):
    """A completed run's summary and its columns by name, read by the one reader of a run folder
    (flapfsi.runs.load_run); TableError naming the file and what is wrong with it."""
    from flapfsi.orchestrator.outputs import OutputError
    from flapfsi.runs import load_run
    run_dir = Path(run_dir)
    try:
        run = load_run(run_dir)
    except OutputError as exc:
        text = str(exc)
        reason = text.split(": ", 1)[-1] if ": " in text else text
        if "results.csv" in text:
            raise TableError(run_dir / "results.csv", f"cannot read the run's results ({reason})") from None
        raise TableError(run_dir / "summary.json", f"not a run folder ({reason})") from None
    summary = run.summary
    if summary.get("status") != "completed":
        raise TableError(run_dir / "summary.json", f"the run did not complete (status {summary.get('status')}): "
                         f"its last wingbeat is not a periodic state; run it again to the end")
    period = summary.get("period")
    if isinstance(period, bool) or not isinstance(period, int | float) or not (0 < period < float("inf")):
        raise TableError(run_dir / "summary.json", f"period {period!r}: not a run's summary (a positive number of "
                         f"seconds is expected); run the scenario again")
    if not isinstance(summary.get("harmonics", {}), dict):
        raise TableError(run_dir / "summary.json", "harmonics: not a run's summary (a table is expected)")
    try:
        rows = run.data
    except OutputError as exc:
        reason = str(exc).split(": ", 1)[-1] if str(exc) else "no header row"
        raise TableError(run_dir / "results.csv", f"cannot read the run's results ({reason})") from None
    if rows.shape[0] == 0:
        raise TableError(run_dir / "results.csv", "holds no rows of results (a header at most)")
    return summary, {name: rows[:, j] for j, name in enumerate(run.names)}


FREEZE_TOLERANCE = 1e-9     # a frozen table's Q against the run's, relative to each mode's largest


@dataclass
class FrozenTable:
    """A table frozen from a run: its file, form, instants per wingbeat, and the largest
    difference of its Q from the run's recorded Q (relative to each mode's largest |Q|)."""

    path: Path
    form: str
    instants: int
    n_modes: int
    deviation: float


def from_run(run_dir, out, form: str = "modal", library=None) -> FrozenTable:
    """Freeze the last wingbeat of a BET run into a table the table FMU replays as that run:
    ``modal``, the recorded ``Q`` and ``F_N``; ``distributed``, the strip loads recomputed with
    every input the run's BET had (``Omega``, ``dOmega``, ``V_inf``, and for two-way ``q``,
    ``dq``, ``ddq``), as the point loads the BET applies to the modes
    (``BladeElements.chordwise_point_loads``). The table is read back as the table FMU reads it;
    unless its ``Q`` equals the run's to FREEZE_TOLERANCE, nothing is written and TableError
    says why."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import reload_scenario
    from flapfsi.studies.reference import one_way_model
    if form not in ("modal", "distributed"):
        raise ValueError(f"form {form!r}: expected modal or distributed")
    summary, data = _run_inputs(run_dir)
    results = Path(run_dir) / "results.csv"
    sc = reload_scenario(summary, library or FlapFsiLibrary())
    m = one_way_model(sc)
    aero = m.roles["aero"]
    t = np.atleast_1d(data["time"])
    window = last_period_window(t, summary["period"])
    if window is None:
        raise TableError(results, "no whole last wingbeat of evenly spaced samples to freeze")
    rows = np.arange(window.start + 1, window.stop)       # one wingbeat: its start closes the period
    frac = np.mod(t[rows] * m.kinematics.f, 1.0)
    order = np.argsort(frac)
    rows, frac = rows[order], frac[order]
    Q_run = np.column_stack([_recorded(data, results, f"{aero}.Q[{k + 1}]", "the run's modal forces")[rows]
                             for k in range(m.wing.n_modes)])
    source = f"frozen from the BET run {Path(run_dir).resolve()} (last wingbeat)"
    if form == "modal":
        cols = {f"Q[{k + 1}]": Q_run[:, k] for k in range(m.wing.n_modes)}
        if f"{aero}.F_N" in data:
            cols["F_N"] = data[f"{aero}.F_N"][rows]
        return _write_frozen(out, "modal", frac, cols, source, m.wing, Q_run)
    inputs = _bet_inputs(sc, m, data, rows, results)
    model = m.aero
    el = model.elements
    points = {"x": [], "y": [], "F_N": []}
    for j in range(rows.size):
        elastic = model.elastic_motion(inputs["q"][j], inputs["dq"][j], inputs["ddq"][j]) if m.two_way else None
        loads = model.strip_loads(inputs["Omega"][j], inputs["dOmega"][j], elastic, inputs["V_inf"][j])
        for name, v in zip(("x", "y", "F_N"), el.chordwise_point_loads(loads)):
            points[name].append(v.ravel())
    per_instant = points["x"][0].size
    cols = {k: np.concatenate(v) for k, v in points.items()}
    return _write_frozen(out, "distributed", np.repeat(frac, per_instant), cols, source + (
        f"; {el.n_strips} strips, each strip's normal force (Eqs. 24-25) as the BET applies it to the modes: "
        f"{per_instant // el.n_strips} points along its chord whose resultant acts at its centre of pressure "
        f"(Eq. 26)"), m.wing, Q_run)


def _recorded(data, results: Path, column: str, what: str) -> np.ndarray:
    if column not in data:
        raise TableError(results, f"{what} were not recorded: add {column.split('[')[0]!r} to [output] record",
                         column=column)
    return np.atleast_1d(data[column])


def _bet_inputs(sc, m, data, rows: np.ndarray, results: Path) -> dict[str, np.ndarray]:
    """Every input the run's BET had in the steps that end at ``rows``: its own recorded input
    where the run recorded it, else the output that fed it at the row the scheme gave it
    (orchestrator.schemes.input_source), else its parameter or start value."""
    from flapfsi.orchestrator.schemes import input_source
    aero = m.roles["aero"]
    given = {v.name: x for v, x in sc.parameters[aero]}
    out = {}
    for name in ("Omega", "dOmega", "V_inf") + (("q", "dq", "ddq") if m.two_way else ()):
        cols = []
        for v in sc.fmus[aero].lookup(name):
            own = f"{aero}.{v.name}"
            src = None if own in data else input_source(sc, aero, v.name)
            if own in data:
                cols.append(data[own][rows])
            elif src is None:
                cols.append(np.full(rows.size, float(given.get(v.name, v.start or 0.0))))
            elif not src.exact:
                raise TableError(results, f"{own} is fed back from {src.column} inside the implicit loop: what the BET "
                                 f"was given equals the recorded output only to the coupling's tolerance; record "
                                 f"{aero}.{name} itself ([output] record) to freeze this run's loads exactly, or freeze "
                                 f"it in the modal form", column=own)
            elif src.column not in data:
                raise TableError(results, f"{own} comes from {src.column}, which the run did not record: record it "
                                 f"(or {aero}.{name}) to freeze the loads", column=src.column)
            else:
                cols.append(data[src.column][rows - src.lag])
        out[name] = np.column_stack(cols)
    return out


def _write_frozen(out, form: str, fractions, cols: dict, description: str, wing: WingModel, Q_run) -> FrozenTable:
    """Write the table beside ``out``, read it back as the table FMU does, and put it in place
    only if its modal forces are the run's."""
    out = check_output_path(Path(out))
    part = out.with_name(out.name + ".part")
    try:
        write_table(part, form, fractions, cols, description)
        table = read_table(part, wing)
        scale = np.abs(Q_run).max(axis=0)
        deviation = float((np.abs(table.Q[:-1] - Q_run) / np.where(scale > 0, scale, 1.0)).max())
        if deviation > FREEZE_TOLERANCE:
            raise TableError(out, f"the {form} table's modal forces differ from the run's by {deviation:.3g} "
                             f"(relative; at most {FREEZE_TOLERANCE:g}): it would not replay this run. Was the run made "
                             f"by another BET (other parameters, wing or version) than its scenario's now?")
        os.replace(part, out)
    finally:
        part.unlink(missing_ok=True)
    return FrozenTable(out, form, table.fractions.size - 1, table.n_modes, deviation)


def import_cfd(csv_path, out, wing: WingModel, n_strips: int = 20, chordwise: int = 1,
               period: float | None = None) -> Path:
    """Element forces of a CFD export (``time`` or ``wingbeat_fraction``, ``x``, ``y``, ``F_N``)
    summed into the BET's strips (and ``chordwise`` segments per strip), each a point load at
    its force centroid. Elements outside the planform are refused (the export's unit, or its
    frame, is not the wing's). Time and memory grow with the export's rows, not rows x instants."""
    csv_path = Path(csv_path)
    need = ["x", "y", "F_N"]
    head, columns, rows = read_csv_table(csv_path, numeric=["time", "wingbeat_fraction"] + need)
    tcol = "wingbeat_fraction" if "wingbeat_fraction" in columns else "time"
    for c in [tcol] + need:
        if c not in columns:
            raise TableError(csv_path, "missing column: expected time (or wingbeat_fraction), x, y, F_N", column=c)
    data = np.array([[values[columns.index(c)] for c in [tcol] + need] for _, values in rows])
    if tcol == "time":
        if period is None and "period" not in head:
            raise TableError(csv_path, "a 'time' column needs --period or a '# period: T' header line", column="time")
        T = period if period is not None else header_period(csv_path, head)
        frac = data[:, 0] / T
    else:
        frac = data[:, 0]
    x, y, F = data[:, 1], data[:, 2], data[:, 3]
    _refuse_outside(csv_path, wing, x, y, [line for line, _ in rows])
    el = BetModel(wing, n_strips=n_strips).elements
    strip = np.clip(((y - wing.y_root) / el.dr).astype(int), 0, n_strips - 1)
    s = np.clip((x - wing.x_le(y)) / wing.chord(y), 0.0, 1.0 - 1e-12)
    cell = strip * chordwise + (s * chordwise).astype(int)            # strip-major, segments along the chord
    instants, which = np.unique(frac, return_inverse=True)
    cells = n_strips * chordwise
    if instants.size > MAX_INSTANTS or instants.size * cells > MAX_TABLE_ROWS:
        raise TableError(csv_path, f"{instants.size:,} instants x {cells} strip segments: a table holds at most "
                         f"{MAX_INSTANTS:,} instants and {MAX_TABLE_ROWS:,} rows; export fewer instants of the wingbeat",
                         column=tcol)
    bins = which * cells + cell
    total = np.bincount(bins, weights=F, minlength=instants.size * cells)
    moment = np.bincount(bins, weights=F * x, minlength=instants.size * cells)
    seg = np.arange(cells) % chordwise
    lo = np.repeat(el.x_le, chordwise) + np.repeat(el.c, chordwise) * seg / chordwise
    hi = lo + np.repeat(el.c, chordwise) / chordwise
    lo, hi = np.tile(lo, instants.size), np.tile(hi, instants.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = np.where(np.abs(total) > 1e-300, moment / total, 0.5 * (lo + hi))
    path = write_table(out, "distributed", np.repeat(instants, cells),
                       {"x": np.clip(xc, lo, hi), "y": np.tile(np.repeat(el.r, chordwise), instants.size), "F_N": total},
                       description=f"imported from {csv_path.name}: element normal forces summed into "
                                   f"{n_strips} strips x {chordwise} chordwise segments, at their force centroids")
    read_table(path, wing)      # the result must be a valid table
    return path


def _refuse_outside(path: Path, wing: WingModel, x, y, lines) -> None:
    """Refuse elements outside the wing's planform, saying how many and, where scaling puts
    them all inside, the unit they look like."""
    outside = outside_planform(wing, x, y)
    if not outside.any():
        return
    n = int(outside.sum())
    hint = ""
    for factor, unit in ((1e-3, "millimetres"), (1e-2, "centimetres")):
        if not outside_planform(wing, factor * x, factor * y).any():
            hint = f"; scaled by {factor:g} every element lies on the wing: the export looks like {unit} (metres expected)"
            break
    i = int(np.argmax(outside))
    raise TableError(path, f"{n} of {x.size} elements lie outside the wing's planform (span {wing.y_root:.6g} .. "
                     f"{wing.y_tip:.6g} m, wing frame){hint}", row=lines[i], column="y")


def table_spanwise_load(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(fractions, r, dF_N)`` of a distributed table: its loads summed over each spanwise
    position (a UVLM table's panels of one spanwise column share their centroid's y)."""
    data = _distributed_rows(path)
    frac, y, F = data[:, 0], data[:, 2], data[:, 3]
    fractions, fi = np.unique(frac, return_inverse=True)
    r, ri = np.unique(np.round(y, 12), return_inverse=True)
    dF = np.zeros((fractions.size, r.size))
    np.add.at(dF, (fi, ri), F)
    return fractions, r, dF


def _distributed_rows(path) -> np.ndarray:
    header, columns, rows = read_csv_table(path)
    need = ["wingbeat_fraction", "x", "y", "F_N"]
    if header.get("form") != "distributed" or any(c not in columns for c in need):
        raise TableError(path, "not a distributed table with columns wingbeat_fraction, x, y, F_N")
    idx = [columns.index(c) for c in need]
    return np.array([[values[i] for i in idx] for _, values in rows])


# --- compare ---------------------------------------------------------------------------------
Q_COLUMN = re.compile(r"^(?P<inst>[^.]+)\.Q\[(?P<k>\d+)\]\Z")


def run_harmonics(run_dir) -> dict[int, dict]:
    """``{k: {1: complex, 3: complex}}`` of the aerodynamic modal forces Q_k of a run."""
    summary, data = _run_inputs(run_dir)
    out = {}
    for name in data:
        m = Q_COLUMN.match(name)
        if m:
            h = summary.get("harmonics", {}).get(name) or harmonics(data["time"], data[name], summary["period"], (1, 3))
            if h is None or not all(str(n) in h["orders"] for n in (1, 3)):
                h = harmonics(data["time"], data[name], summary["period"], (1, 3))
            z = as_complex(h)
            out[int(m["k"])] = {n: z[n] for n in (1, 3)}
    if not out:
        raise TableError(Path(run_dir) / "results.csv", "no recorded aerodynamic modal force '<instance>.Q[k]'")
    return out


def compare(*runs, names=None) -> str:
    """Table 4 for two or more runs: |X| and phase at w and 3w of Q_1, Q_2 per run, then each run
    but the last against the last (the reference; the paper's A = BET, B = CFD): % difference in
    magnitude, and phase of the last minus phase of the run."""
    if len(runs) < 2:
        raise ValueError("compare needs at least two runs")
    names = list(names or [chr(ord("A") + i) for i in range(len(runs))])
    hs = [run_harmonics(r) for r in runs]
    modes = sorted(set.intersection(*(set(h) for h in hs)))[:2]
    heads = [f"{nm} Q_{k}" for k in modes for nm in names]
    lines = [f"{nm} = {r}" for nm, r in zip(names, runs)]
    lines.append(f"{'':<18}" + "".join(f"{h:>12}" for h in heads))
    for label, fn in (("|w|", lambda z: abs(z[1])), ("|3w|", lambda z: abs(z[3])),
                      ("angle w (rad)", lambda z: np.angle(z[1])), ("angle 3w (rad)", lambda z: np.angle(z[3]))):
        lines.append(f"{label:<18}" + "".join(f"{fn(r[k]):>12.4g}" for k in modes for r in hs))
    ref, blank = hs[-1], f"{'':>12}" * (len(runs) - 1)
    for i, a in enumerate(hs[:-1]):
        who = "" if len(runs) == 2 else f"{names[i]} "
        for n in (1, 3):               # "-" where the reference (or the run) has no such harmonic
            lines.append(f"{who + '|' + ('w' if n == 1 else '3w') + '| % diff':<18}" + "".join(
                (f"{100 * (abs(a[k][n]) - abs(ref[k][n])) / abs(ref[k][n]):>12.3g}" if ref[k][n] != 0 else f"{'-':>12}")
                + blank for k in modes))
        for n in (1, 3):
            lines.append(f"{who + 'd angle ' + ('w' if n == 1 else '3w') + ' (rad)':<18}" + "".join(
                (f"{np.angle(ref[k][n] / a[k][n]):>12.3g}" if a[k][n] != 0 and ref[k][n] != 0 else f"{'-':>12}")
                + blank for k in modes))
    return "\n".join(lines)
