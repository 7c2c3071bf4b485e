"""How close co-simulation comes to the monolithic solution, and how fast it converges.

The measure: for every mode k and harmonic n in (1, 3), the relative complex error of the
steady-state harmonic of ``q_k`` over the last wingbeat, ``|X_n - X_n^ref| / |X_n^ref|``, which
holds magnitude and phase together; the study reports the worst, and magnitude (%) and phase
(rad) errors apart.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from flapfsi.orchestrator.harmonics import as_complex, harmonics
from flapfsi.orchestrator.master import Master, RunError, RunInterrupted
from flapfsi.orchestrator.outputs import save_figure, write_atomic
from flapfsi.orchestrator.scenario import Scenario
from flapfsi.plotting import pyplot
from flapfsi.studies.monolithic import solve_model
from flapfsi.studies.reference import one_way_model

STEPS = (25, 50, 100, 200, 400, 800)


def reference_harmonics(sc: Scenario, samples: int = 1000) -> dict:
    """Monolithic harmonics of every q_k over the last wingbeat: ``{k: {n: complex}}``."""
    m = one_way_model(sc)
    T = sc.period
    t = np.concatenate([[sc.start], sc.stop - T + T * np.arange(samples + 1) / samples])
    sol = solve_model(m, t)
    return {k: as_complex(harmonics(sol["time"][1:], sol["q"][1:, k], T, (1, 3))) for k in range(m.wing.n_modes)}


def cosim_harmonics(sc: Scenario) -> dict:
    """Co-simulated harmonics of the structure's q_k."""
    m = one_way_model(sc)
    inst = m.instances["structure"]
    result = Master(sc).run(None)
    return {k: as_complex(harmonics(result.time, result.column(f"{inst}.q[{k + 1}]"), sc.period, (1, 3)))
            for k in range(m.wing.n_modes)}


def errors(cosim: dict, ref: dict) -> dict:
    rel = max(abs(cosim[k][n] - ref[k][n]) / abs(ref[k][n]) for k in ref for n in ref[k])
    mag = max(abs(abs(cosim[k][n]) / abs(ref[k][n]) - 1) for k in ref for n in ref[k])
    phase = max(abs(np.angle(cosim[k][n] / ref[k][n])) for k in ref for n in ref[k])
    return {"relative": float(rel), "magnitude_pct": float(100 * mag), "phase_rad": float(phase)}


def convergence_study(sc: Scenario, steps=STEPS, input_orders=(2,), on_progress=None) -> list[dict]:
    """Error against the monolithic solution for each steps-per-wingbeat and input order;
    ``on_progress(done, total)`` after the reference and after each co-simulation."""
    ref = reference_harmonics(sc)
    total = 1 + len(steps) * len(input_orders)
    if on_progress is not None:
        on_progress(1, total)
    struct = one_way_model(sc).instances["structure"]
    rows = []
    for order in input_orders:
        with_order = sc.with_changes({f"{struct}.input_order": order})    # checked as a scenario file's
        for n in steps:
            sc_n = with_order.with_steps(n)
            try:
                rows.append({"steps_per_wingbeat": n, "input_order": order, **errors(cosim_harmonics(sc_n), ref)})
                if on_progress is not None:
                    on_progress(1 + len(rows), total)
            except RunInterrupted as exc:      # keep the rows finished so far for the caller to write
                _orders(rows, input_orders)
                exc.rows = rows
                raise
    _orders(rows, input_orders)
    return rows


def _orders(rows: list[dict], input_orders) -> None:
    """The observed order between successive refinements of each input order."""
    for order in input_orders:
        sub = [r for r in rows if r["input_order"] == order]
        for a, b in zip(sub, sub[1:]):
            b["observed_order"] = math.log(a["relative"] / b["relative"]) / math.log(b["steps_per_wingbeat"] / a["steps_per_wingbeat"])


def _refinement_axes(ax, steps, ylabel: str, title: str) -> None:
    """Log-log axes of a step refinement: the steps per wingbeat as ticks."""
    from matplotlib.ticker import NullFormatter
    ax.set_xticks(steps, [str(n) for n in steps])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("steps per wingbeat")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)


def write_study(rows: list[dict], out: Path, title: str) -> tuple[Path, Path]:
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# {title}", "",
             "| steps per wingbeat | input order | worst relative error | magnitude [%] | phase [rad] | observed order |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        order = f"{r['observed_order']:.2f}" if "observed_order" in r else ""
        lines.append(f"| {r['steps_per_wingbeat']} | {r['input_order']} | {r['relative']:.3e} | "
                     f"{r['magnitude_pct']:.4f} | {r['phase_rad']:.2e} | {order} |")
    table = out / "accuracy.md"
    write_atomic(table, "\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(5.5, 4.2), constrained_layout=True)
    for order in sorted({r["input_order"] for r in rows}):
        sub = [r for r in rows if r["input_order"] == order]
        n = np.array([r["steps_per_wingbeat"] for r in sub])
        e = np.array([r["relative"] for r in sub])
        label = {0: "held inputs", 1: "linear in time", 2: "quadratic in time"}.get(order, str(order))
        ax.loglog(n, e, "o-", label=label)
        for p, style in ((1, ":"), (2, "--"), (3, "-.")):
            if p == order + 1:
                ax.loglog(n, e[0] * (n[0] / n) ** p, "k" + style, lw=0.8, label=f"slope -{p}")
    _refinement_axes(ax, sorted({r["steps_per_wingbeat"] for r in rows}),
                     "worst relative error of q_k harmonics (w, 3w)", title)
    plot = out / "accuracy.png"
    save_figure(fig, plot, dpi=110)
    plt.close(fig)
    return table, plot


ESTIMATE_FOLDER = "error_estimate"


def richardson(x_h: complex, x_h2: complex, x_h4: complex) -> dict:
    """Estimated error of ``x_h`` from the same quantity at h/2 and h/4: the observed order
    ``p = log2(|x_h - x_h2| / |x_h2 - x_h4|)`` and ``|x_h - x_h2| / (1 - 2**-p)``. Where the
    differences do not shrink the refinements are not in the asymptotic range: no estimate."""
    d1, d2 = abs(x_h - x_h2), abs(x_h2 - x_h4)
    scale = abs(x_h)
    if d1 <= 1e-13 * max(scale, abs(x_h2)):            # already converged to round-off
        return {"absolute": float(d1), "relative": float(d1 / scale) if scale else None, "order": None}
    if d2 >= d1:
        return {"absolute": None, "relative": None, "order": None}
    p = math.log2(d1 / d2)
    err = d1 / (1 - 2.0 ** -p)
    return {"absolute": float(err), "relative": float(err / scale) if scale else None, "order": float(p)}


def estimate_errors(sc: Scenario, summary: dict, out: Path | None) -> dict:
    """The run's harmonics' errors, estimated by repeating it at half and a quarter of the step
    (runs kept in ``out/error_estimate/steps_<n>``; without ``out``, their summaries in memory):
    ``{variable: {order: richardson(...)}}``."""
    steps = int(round(sc.period / sc.step))
    finer = []
    for n in (2 * steps, 4 * steps):
        if out is None:
            result = Master(sc.with_steps(n), keep_rows=False).run(None)
        else:
            result = Master(sc.with_steps(n)).run(Path(out) / ESTIMATE_FOLDER / f"steps_{n}")
        finer.append(result.summary.get("harmonics") or {})
    estimate = {}
    for name, h in (summary.get("harmonics") or {}).items():
        x_h, x_h2, x_h4 = as_complex(h), as_complex(finer[0][name]), as_complex(finer[1][name])
        estimate[name] = {str(n): richardson(x_h[n], x_h2[n], x_h4[n]) for n in x_h}
    return {"steps_per_wingbeat": [steps, 2 * steps, 4 * steps], "harmonics": estimate}


AUTO_FOLDER = "auto_step"


class StepNotFound(RunError):
    """``steps_per_wingbeat = "auto"`` reached its largest step count above the tolerance (the
    refinements are kept in ``out_dir``)."""

    def __init__(self, message: str, out_dir: Path):
        super().__init__(message, out_dir, 0)


def finest_error(x_h: complex, x_h2: complex, x_h4: complex) -> float | None:
    """Estimated relative error of ``x_h4``, the finest of three refinements: the last difference
    over ``2**p - 1`` with the observed order ``p`` (richardson); None where there is no order."""
    e = richardson(x_h, x_h2, x_h4)
    d2 = abs(x_h2 - x_h4)
    if e["order"] is None:
        return None if e["absolute"] is None else (d2 / abs(x_h4) if abs(x_h4) else 0.0)
    return d2 / (2.0 ** e["order"] - 1.0) / abs(x_h4) if abs(x_h4) else None


def _worst_error(on: list[str], runs: list[dict]) -> float | None:
    """The largest estimated relative error of the finest run over every harmonic of ``on``;
    harmonics below 1e-9 of their variable's largest are ignored (zero up to round-off)."""
    worst = 0.0
    for name in runs[-1]:
        if name.split("[")[0] not in on:
            continue
        xs = [as_complex(r[name]) for r in runs[-3:]]
        top = max(abs(v) for v in xs[-1].values())
        for n, x in xs[-1].items():
            if abs(x) <= 1e-9 * top:
                continue
            e = finest_error(xs[0][n], xs[1][n], x)
            if e is None:
                return None
            worst = max(worst, e)
    return worst


def auto_step_run(sc: Scenario, out: Path | None, on_warning=None):
    """``steps_per_wingbeat = "auto"``: the run at ``first``, 2x, 4x ... steps per wingbeat (each an
    ordinary run in ``out/auto_step/steps_<n>``, or in memory without ``out``) until the finest's
    estimated error (Richardson, observed order, over ``sc.auto_step.on``) is below the tolerance;
    that run's results and summary become the run's, with an ``auto_step`` entry saying what was
    chosen and why. Returns the master's RunResult of it (in ``out``, or in memory)."""
    from flapfsi.orchestrator.outputs import write_atomic
    from flapfsi.orchestrator.recorder import SUMMARY, summary_text
    auto, out = sc.auto_step, None if out is None else Path(out)
    n, runs, tried = auto.first, [], []
    while True:
        folder = None if out is None else out / AUTO_FOLDER / f"steps_{n}"
        result = Master(sc.with_steps(n)).run(folder, on_warning=on_warning)
        runs.append(result.summary.get("harmonics") or {})
        error = _worst_error(auto.on, runs) if len(runs) >= 3 else None
        tried.append({"steps_per_wingbeat": n, "estimated_error": error})
        if error is not None and error <= auto.tolerance:
            break
        if 2 * n > auto.largest:
            where = f"the runs are in {out / AUTO_FOLDER}" if out is not None else "the finest run is the error's result"
            exc = StepNotFound(f"{sc.file}: [time] tolerance {auto.tolerance:g} not reached by {n} steps per "
                               f"wingbeat (estimated errors {[t['estimated_error'] for t in tried]}); {where}; "
                               f"raise max_steps_per_wingbeat or the tolerance", out)
            exc.result = result if out is None else None
            raise exc
        n *= 2
    result.summary = {**result.summary, "auto_step": {"tolerance": auto.tolerance, "on": auto.on,
                                                      "steps_per_wingbeat": n, "estimated_error": error,
                                                      "refinements": tried}}
    if out is not None:
        (folder / "results.csv").replace(out / "results.csv")
        shutil.rmtree(folder)           # its summary is the run's now
        write_atomic(out / SUMMARY, summary_text(result.summary))
        result.out_dir = out
    return result


def energy_balance_study(sc: Scenario, steps=(50, 100, 200, 400), on_progress=None) -> list[dict]:
    """The energy balance of Eq. 18 (docs/conventions.md) at each number of steps per wingbeat:
    the mean power of the forcing into the modes, the mean structural dissipation, their relative
    difference (forcing - dissipated) / dissipated, signed, and the observed order of its
    magnitude (it is zero for the exact solution)."""
    from flapfsi.physical import for_scenario
    rows = []
    for i, n in enumerate(steps):
        run_sc = sc.with_steps(n)
        section = for_scenario(run_sc)
        if section is None:
            raise ValueError(f"{sc.file}: no wing structure to take the energy balance of")
        summary = Master(run_sc, sections=[section], keep_rows=False).run(None).summary
        e = (summary.get("physical") or {}).get("energy")
        if e is None:
            raise ValueError(f"{sc.file}: the energy balance needs the structure's q, dq, Q_inertial, its "
                             f"modal force and the kinematics' Omega recorded ([output] record)")
        row = {"steps_per_wingbeat": n, **e}
        if rows and rows[-1]["relative_difference"] != 0 and e["relative_difference"] != 0:
            row["observed_order"] = (math.log(abs(rows[-1]["relative_difference"] / e["relative_difference"]))
                                     / math.log(n / rows[-1]["steps_per_wingbeat"]))
        rows.append(row)
        if on_progress is not None:
            on_progress(i + 1, len(steps))
    return rows


def write_energy_study(studies: dict[str, list[dict]], out: Path) -> tuple[Path, Path]:
    """energy_balance.md (a table per scenario) and energy_balance.png (relative difference against
    steps per wingbeat, log-log, one line per scenario)."""
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Energy balance of the modes (Eq. 18 over the last wingbeat)", ""]
    fig, ax = plt.subplots(figsize=(5.5, 4.2), constrained_layout=True)
    for label, rows in studies.items():
        lines += [f"## {label}", "", "| steps per wingbeat | forcing into the modes [mW] | dissipated [mW] | "
                  "(forcing - dissipated) / dissipated | observed order |", "|---:|---:|---:|---:|---:|"]
        for r in rows:
            order = f"{r['observed_order']:.2f}" if "observed_order" in r else ""
            lines.append(f"| {r['steps_per_wingbeat']} | {1e3 * r['forcing_power_mean_W']:.5g} | "
                         f"{1e3 * r['dissipation_mean_W']:.5g} | {r['relative_difference']:+.3e} | {order} |")
        lines.append("")
        n = np.array([r["steps_per_wingbeat"] for r in rows])
        ax.loglog(n, [abs(r["relative_difference"]) for r in rows], "o-", label=label)
    n = np.array(sorted({r["steps_per_wingbeat"] for rows in studies.values() for r in rows}))
    last = next(iter(studies.values()))[-1]           # the reference slope through the first study's finest
    ax.loglog(n, abs(last["relative_difference"]) * (last["steps_per_wingbeat"] / n), "k:", lw=0.8, label="slope -1")
    _refinement_axes(ax, list(n), "|forcing power - dissipation| / dissipation",
                     "Energy balance of the modes over the last wingbeat")
    table, plot = out / "energy_balance.md", out / "energy_balance.png"
    write_atomic(table, "\n".join(lines))
    save_figure(fig, plot, dpi=110)
    plt.close(fig)
    return table, plot
