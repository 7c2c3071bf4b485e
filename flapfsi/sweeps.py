"""Sweeps of wing scenarios: what each case adds to the table (its physical results), and Fig. 9.

The sweep machinery itself is FMI-generic (flapfsi.orchestrator.sweep); this is what a wing study
adds on top of it.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from flapfsi.orchestrator.outputs import save_figure
from flapfsi.orchestrator.scenario import angle
from flapfsi.plotting import pyplot
from flapfsi.quantities import PhysicalSummary


class WingMetrics:
    """What each case adds to the sweep's table: its physical results over the last wingbeat
    (flapfsi.physical, with the base scenario's [flight]): mean lift along ``up`` and the weight
    support, the mean force in XYZ, mean aerodynamic power, peak tip deflection and twist, the
    energy balance's closure: the quantities of flapfsi.quantities.PhysicalSummary marked for a
    sweep, by their names there. Runs on the Dask workers (``run_sweep(..., case_metrics=...)``), so
    it holds only data: the [flight] table."""

    def __init__(self, flight_table: dict | None = None):
        self.flight_table = dict(flight_table or {})

    def sections(self, sc) -> list:
        """The summary section the case's run computes from its last wingbeat in memory (the
        run then needs no results file)."""
        from flapfsi.flight import Flight
        from flapfsi.physical import for_scenario
        section = for_scenario(sc, Flight.from_table(self.flight_table))
        return [] if section is None or not sc.period else [section]

    def __call__(self, result, sc) -> dict:
        ph = result.summary.get("physical")     # none: no wing, no period, or the section failed (a warning)
        if ph is None:
            return {}
        return PhysicalSummary.from_summary(ph).given("sweep")


def _angles(out: Path) -> set[str]:
    """The parameters the sweep file gives in degrees (results.csv holds them in radians)."""
    from flapfsi.orchestrator.sweep import load_sweep
    try:
        sw = load_sweep(json.loads((out / "sweep.json").read_text())["sweep"])
    except (OSError, ValueError, KeyError, TypeError):
        return set()
    values = lambda spec: spec if isinstance(spec, list) else list(spec.values())   # noqa: E731
    return {f"param:{name}" for name, spec in sw.parameters.items()
            if any(isinstance(v, str) and angle(None, "", v) is not None for v in values(spec))}


def sweep_plot(out: Path) -> Path:
    """Fig. 9: per varied parameter, the % magnitude difference and the phase difference at w and
    3w of Q_1 and Q_2 between the base model and the compared one."""
    import csv
    plt = pyplot()
    out = Path(out)
    try:
        with open(out / "results.csv") as fh:
            rows = [r for r in csv.DictReader(fh) if r.get("status") == "ok"]
    except OSError as exc:
        raise ValueError(f"{out / 'results.csv'}: cannot read the sweep's table ({exc.strerror or exc}); "
                         f"is {out} a sweep folder?") from None
    qcols = sorted({k.split("|")[0] for k in rows[0] if re.match(r"^[^:|]+\.Q\[\d\]\|", k)}) if rows else []
    if not rows or not any(k.startswith("compare:") for k in rows[0]):
        raise ValueError(f"{out / 'results.csv'}: no compared model in this sweep (add compare = ... to the sweep file)")
    params = [k for k in rows[0] if k.startswith("param:")]
    varied = {p: [r for r in rows if r.get(p)] for p in params}
    angles = _angles(out)
    x_of = lambda p, r: math.degrees(float(r[p])) if p in angles else float(r[p])   # noqa: E731
    fig, axes = plt.subplots(2, len(params), figsize=(3.6 * len(params), 6), squeeze=False, constrained_layout=True)
    for j, p in enumerate(params):
        rs = sorted(varied[p], key=lambda r: x_of(p, r))
        x = [x_of(p, r) for r in rs]
        unit = "deg" if p in angles else ""
        for q in qcols[:2]:
            for n, style in (("1", "o-"), ("3", "s--")):
                a = np.array([float(r[f"{q}|{n}w|mag"]) for r in rs])
                b = np.array([float(r[f"compare:{q}|{n}w|mag"]) for r in rs])
                pa_ = np.array([float(r[f"{q}|{n}w|phase"]) for r in rs])
                pb = np.array([float(r[f"compare:{q}|{n}w|phase"]) for r in rs])
                label = f"{q.split('.')[1]} {'w' if n == '1' else '3w'}"
                axes[0, j].plot(x, 100 * (a - b) / b, style, label=label)
                axes[1, j].plot(x, np.angle(np.exp(1j * (pb - pa_))), style, label=label)
        axes[0, j].set_title(p.split(":", 1)[1], fontsize=9)
        axes[1, j].set_xlabel(unit or "value")
        for ax in axes[:, j]:
            ax.grid(lw=0.3)
    axes[0, 0].set_ylabel("magnitude difference [%]")
    axes[1, 0].set_ylabel("phase difference [rad]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Sensitivity of the modal forces: base model against the compared one (Fig. 9)", fontsize=10)
    path = out / "sensitivity.png"
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def advance_ratio_plot(out: Path, library=None) -> Path:
    """|Q_k| and |q_k| at w, 2w and 3w against the advance ratio ``J = |U| / (2 (2 alpha0) f R)``
    (the flight speed over the mean wingtip speed of the stroke) for a sweep over the hinge's
    velocity ``kinematics.U``; the plotted numbers also go to a CSV beside the PNG."""
    import csv
    import json

    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from flapfsi.studies.analysis import kinematics_parameters
    from flapfsi.studies.reference import one_way_model
    out = Path(out)
    try:
        info = json.loads((out / "sweep.json").read_text())
        with open(out / "results.csv") as fh:
            rows = [r for r in csv.DictReader(fh) if r.get("status") == "ok"]
    except (OSError, ValueError) as exc:
        raise ValueError(f"{out}: not a finished sweep folder ({getattr(exc, 'strerror', None) or exc})") from None
    m = one_way_model(load_scenario(info["base"], library or FlapFsiLibrary()))
    k = kinematics_parameters(m.kinematics)
    tip_speed = 4 * abs(k.get("alpha0", 0.0)) * m.kinematics.f * m.wing.span
    base_U = np.linalg.norm(m.U) if m.U is not None else 0.0
    inst = m.instances
    speed_key = f"param:{inst['kinematics']}.U"
    speeds = [np.linalg.norm(json.loads(r[speed_key])) if r.get(speed_key) else base_U for r in rows]
    order = np.argsort(speeds)
    J = np.array(speeds)[order] / tip_speed
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), constrained_layout=True)
    table = {"advance_ratio": J}
    for col, (var, label) in enumerate(((f"{inst['aero']}.Q", "|Q_k| [N/sqrt(kg)]"),
                                        (f"{inst['structure']}.q", "|q_k| [m sqrt(kg)]"))):
        for k_ in (1, 2):
            ax = axes[k_ - 1, col]
            for n, style in (("1", "o-"), ("2", "^:"), ("3", "s--")):
                key = f"{var}[{k_}]|{n}w|mag"
                if key not in rows[0]:
                    continue
                y = np.array([float(rows[i][key]) for i in order])
                table[key] = y
                ax.plot(J, y, style, label=f"{n}w")
            ax.set_title(f"{var.split('.')[1]}_{k_}", fontsize=9)
            ax.set_ylabel(label)
            ax.set_xlabel("advance ratio J")
            ax.grid(lw=0.3)
            ax.legend(fontsize=8)
    fig.suptitle(f"Forward flight: modal forces and responses against advance ratio (mean tip speed "
                 f"{tip_speed:.3g} m/s)", fontsize=10)
    path = out / "advance_ratio.png"
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    np.savetxt(out / "advance_ratio.csv", np.column_stack(list(table.values())), delimiter=",",
               header=",".join(table), comments="")
    return path
