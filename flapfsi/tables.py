"""``flapfsi table ...`` and ``flapfsi compare``: make aerodynamic tables and compare runs."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from flapfsi.fmus.aero_table import TableError, read_csv_table, read_table, write_table
from flapfsi.fmus.bet import blade_elements, strip_loads
from flapfsi.fmus.wing import WingModel
from flapfsi.orchestrator.harmonics import as_complex, harmonics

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
    run_dir = Path(run_dir)
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise TableError(run_dir / "summary.json", f"not a run folder ({reason})") from None
    if not isinstance(summary, dict) or summary.get("status") != "completed":
        status = summary.get("status") if isinstance(summary, dict) else "unreadable"
        raise TableError(run_dir / "summary.json", f"the run did not complete (status {status}): "
                         f"its last wingbeat is not a periodic state; run it again to the end")
    try:
        data = np.genfromtxt(run_dir / "results.csv", delimiter=",", names=True, deletechars="")
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise TableError(run_dir / "results.csv", f"cannot read the run's results ({reason})") from None
    return summary, data


def from_run(run_dir, out, form: str = "modal", library=None) -> Path:
    """Freeze the last wingbeat of a BET run into a table (modal, or distributed by strips)."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from flapfsi.studies.reference import one_way_model
    summary, data = _run_inputs(run_dir)
    sc = load_scenario(summary["scenario"], library or FlapFsiLibrary())
    m = one_way_model(sc)
    aero, kin = m.instances["bet"], m.instances["kinematics"]
    T = summary["period"]
    t = data["time"]
    last = t >= t[-1] - T + 0.5 * summary["time"]["step"]
    frac = np.mod(t[last] * m.kinematics.f, 1.0)
    order = np.argsort(frac)
    frac = frac[order]
    source = f"frozen from the BET run {Path(run_dir).resolve()} (last wingbeat)"
    if form == "modal":
        cols = {f"Q[{k + 1}]": data[f"{aero}.Q[{k + 1}]"][last][order] for k in range(m.wing.n_modes)}
        cols["F_N"] = data[f"{aero}.F_N"][last][order]
        return write_table(out, "modal", frac, cols, description=source)
    el = blade_elements(m.wing, m.n_strips)
    rows = {"x": [], "y": [], "F_N": []}
    fr = []
    for j in np.flatnonzero(last)[order]:
        Omega = [data[f"{kin}.Omega[{i}]"][j] for i in (1, 2, 3)]
        dOmega = [data[f"{kin}.dOmega[{i}]"][j] for i in (1, 2, 3)]
        loads = strip_loads(el, m.coef, Omega, dOmega)
        fr += [np.mod(data["time"][j] * m.kinematics.f, 1.0)] * el.n_strips
        rows["x"] += list(loads.x_cp)
        rows["y"] += list(el.r)
        rows["F_N"] += list(loads.dF_N + loads.dF_AM)
    return write_table(out, "distributed", np.array(fr), {k: np.array(v) for k, v in rows.items()},
                       description=source + f"; {el.n_strips} strips: normal force at the centre of pressure")


def import_cfd(csv_path, out, wing: WingModel, n_strips: int = 20, chordwise: int = 1,
               period: float | None = None) -> Path:
    """Element forces of a CFD export (``time`` or ``wingbeat_fraction``, ``x``, ``y``, ``F_N``)
    summed into the BET's strips (and ``chordwise`` segments per strip), each a point load at
    its force centroid."""
    csv_path = Path(csv_path)
    need = ["x", "y", "F_N"]
    head, columns, rows = read_csv_table(csv_path, numeric=["time", "wingbeat_fraction"] + need)
    tcol = "wingbeat_fraction" if "wingbeat_fraction" in columns else "time"
    for c in [tcol] + need:
        if c not in columns:
            raise TableError(csv_path, "missing column: expected time (or wingbeat_fraction), x, y, F_N", column=c)
    data = np.array([[values[columns.index(c)] for c in [tcol] + need] for _, values in rows])
    if tcol == "time":
        T = period or (float(head["period"]) if "period" in head else None)
        if T is None:
            raise TableError(csv_path, "a 'time' column needs --period or a '# period: T' header line", column="time")
        frac = data[:, 0] / T
    else:
        frac = data[:, 0]
    el = blade_elements(wing, n_strips)
    x, y, F = data[:, 1], data[:, 2], data[:, 3]
    strip = np.clip(((y - wing.y_root) / el.dr).astype(int), 0, n_strips - 1)
    s = np.clip((x - wing.x_le(y)) / wing.chord(y), 0.0, 1.0 - 1e-12)
    seg = (s * chordwise).astype(int)
    out_rows = {"x": [], "y": [], "F_N": []}
    fr = []
    for tu in np.unique(frac):
        at = frac == tu
        for i in range(n_strips):
            for k in range(chordwise):
                sel = at & (strip == i) & (seg == k)
                total = F[sel].sum()
                lo = el.x_le[i] + el.c[i] * k / chordwise
                hi = el.x_le[i] + el.c[i] * (k + 1) / chordwise
                xc = (F[sel] * x[sel]).sum() / total if abs(total) > 1e-300 else 0.5 * (lo + hi)
                fr.append(tu)
                out_rows["x"].append(min(max(xc, lo), hi))
                out_rows["y"].append(el.r[i])
                out_rows["F_N"].append(total)
    path = write_table(out, "distributed", np.array(fr), {k: np.array(v) for k, v in out_rows.items()},
                       description=f"imported from {csv_path.name}: element normal forces summed into "
                                   f"{n_strips} strips x {chordwise} chordwise segments, at their force centroids")
    read_table(path, wing)      # the result must be a valid table
    return path


# --- compare ---------------------------------------------------------------------------------
Q_COLUMN = re.compile(r"^(?P<inst>[^.]+)\.Q\[(?P<k>\d+)\]$")


def run_harmonics(run_dir) -> dict[int, dict]:
    """``{k: {1: complex, 3: complex}}`` of the aerodynamic modal forces Q_k of a run."""
    summary, data = _run_inputs(run_dir)
    out = {}
    for name in data.dtype.names:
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
        for n in (1, 3):
            lines.append(f"{who + '|' + ('w' if n == 1 else '3w') + '| % diff':<18}" + "".join(
                f"{100 * (abs(a[k][n]) - abs(ref[k][n])) / abs(ref[k][n]):>12.3g}{blank}" for k in modes))
        for n in (1, 3):
            lines.append(f"{who + 'd angle ' + ('w' if n == 1 else '3w') + ' (rad)':<18}" + "".join(
                f"{np.angle(ref[k][n] / a[k][n]):>12.3g}{blank}" for k in modes))
    return "\n".join(lines)
