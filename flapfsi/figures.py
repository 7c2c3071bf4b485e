"""Figures of runs, as in the paper's Sec. 3: over the last wingbeat, runs overlaid.

  normal_force     F_N against t/T (Fig. 6)
  modal_forces     aerodynamic Q_1, Q_2 ... (Fig. 7)
  force_balance    aerodynamic against inertial-elastic modal force, per mode (Fig. 10)
  responses        q_k normalised by the first run's largest |q_k| (Fig. 11)
  harmonics        |X_n| and phase of q_k at each order of the summary
  physical         (``--physical``) tip deflection, twist, lift, power (flapfsi.physical)

Each figure is written as PNG (and SVG on request) with a sidecar CSV beside it holding exactly
the plotted arrays, one column per curve (``<run label>: <variable>``), so a figure's numbers can
be read back and checked.
"""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from flapfsi.orchestrator.outputs import save_figure, write_atomic
from flapfsi.plotting import pyplot
from flapfsi.runs import RunData
from flapfsi.runs import RunData as Run
from flapfsi.runs import load_run as read_run


class FigureError(ValueError):
    """A run folder that cannot be drawn (``flapfsi plot``, ``animate``, `Run.plot`): names the
    folder and what is missing."""


def load_run(folder) -> Run:
    """A run that can be drawn: a run folder read as every run is (flapfsi.runs.load_run), or a
    run in memory as it is, with a period and a whole wingbeat recorded; else FigureError saying
    what is missing."""
    from flapfsi.orchestrator.outputs import OutputError
    if isinstance(folder, RunData):
        run, folder = folder, folder.folder or "the run in memory"
    else:
        folder = Path(folder)
        for path in (folder / "summary.json", folder / "results.csv"):
            if not path.is_file():
                raise FigureError(f"{folder}: no {path.name}: not a run folder (flapfsi run writes one)")
        try:
            run = read_run(folder)
        except OutputError as exc:
            raise FigureError(str(exc)) from None
    if run.period is None:
        raise FigureError(f"{folder}: summary.json has no period (a positive number of seconds): the figures are "
                          f"over a wingbeat")
    try:
        data = run.data
    except OutputError as exc:
        raise FigureError(str(exc)) from None
    if data.shape[0] < 2 or data[-1, 0] - data[0, 0] < run.period * (1 - 1e-9):
        raise FigureError(f"{folder}: less than one wingbeat recorded")
    return run


def last_wingbeat(run: Run) -> tuple[np.ndarray, slice]:
    from flapfsi.orchestrator.outputs import OutputError
    try:
        return run.last_wingbeat()
    except OutputError as exc:
        raise FigureError(str(exc)) from None


def _labels(runs: list[Run]) -> list[str]:
    """Run labels, made unique (the folder name added where two titles agree)."""
    labels = [r.label for r in runs]
    return [f"{r.label} ({r.folder.name if r.folder is not None else i + 1})" if labels.count(r.label) > 1 else r.label
            for i, r in enumerate(runs)]


def _modes(runs: list[Run], pattern: str) -> list[int]:
    ks = set()
    for r in runs:
        ks |= {int(re.search(r"\[(\d+)\]$", n).group(1)) for n in r.matching(pattern)}
    return sorted(ks)


def _column_of(run: Run, pattern: str) -> str | None:
    found = run.matching(pattern)
    return found[0] if found else None


def plot_runs(folders, out: Path, formats=("png",)) -> list[Path]:
    """Every figure that the runs' recorded variables allow, into ``out``; the paths written
    (``folders``: run folders, or runs in memory)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (fig, table) in figures_of([load_run(f) for f in folders]).items():
        for fmt in formats:
            path = out / f"{name}.{fmt}"
            save_figure(fig, path, dpi=120)
            written.append(path)
        written.append(_write_table(out / f"{name}.csv", table))
        pyplot().close(fig)
    return written


def figures_of(runs: list[Run]) -> dict[str, tuple]:
    """``{name: (matplotlib figure, its data as columns)}`` of every figure the runs' recorded
    variables allow (``FIGURES``), none written; the caller closes them."""
    labels = _labels(runs)
    made = ((name, draw(runs, labels)) for name, draw in FIGURES.items())
    return {name: m for name, m in made if m is not None}


def _write_table(path: Path, table: dict[str, np.ndarray]) -> Path:
    """Columns of possibly different lengths (runs of different steps), blank where one ends."""
    names = list(table)
    length = max(len(v) for v in table.values())
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(names)
    for i in range(length):
        w.writerow([repr(float(table[n][i])) if i < len(table[n]) else "" for n in names])
    write_atomic(path, text.getvalue())
    return path


def read_table(path: Path) -> dict[str, np.ndarray]:
    """A sidecar CSV back as arrays (blank cells dropped)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    out = {}
    for j, name in enumerate(rows[0]):
        out[name] = np.array([float(r[j]) for r in rows[1:] if r[j] != ""])
    return out


def _has(run: Run, col: str | None) -> bool:
    """Whether the run has the quantity: recorded, and not zero throughout (a table FMU without
    F_N, or vacuum's aerodynamic loads, output 0: there is nothing to draw)."""
    return col is not None and bool(np.any(run.column(col)))


def _time_figure(runs, labels, panels, ylabel, title, scale=None):
    """Panels of (column pattern, panel title); each run's curve over its last wingbeat, for the
    runs that have the quantity (the panel's title names those without)."""
    plt = pyplot()
    shown = [(p, t) for p, t in panels if any(_has(r, _column_of(r, p)) for r in runs)]
    if not shown:
        return None
    fig, axes = plt.subplots(len(shown), 1, figsize=(6.4, 2.6 * len(shown) + 0.6), sharex=True, squeeze=False)
    table = {}
    for ax, (pattern, panel) in zip(axes[:, 0], shown):
        without = [label for r, label in zip(runs, labels) if not _has(r, _column_of(r, pattern))]
        if without:
            panel += f" (none in {', '.join(without)})"
        for k, (r, label) in enumerate(zip(runs, labels)):
            col = _column_of(r, pattern)
            if not _has(r, col):
                continue
            s, rows = last_wingbeat(r)
            y = r.data[rows, r.names.index(col)] / (scale(pattern, col) if scale else 1.0)
            ax.plot(s, y, label=label, color=f"C{k}")
            table[f"{label}: t/T [{col}]"] = s
            table[f"{label}: {col}"] = y
        ax.set_ylabel(ylabel)
        ax.set_title(panel, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("wingbeat fraction t/T")
    fig.suptitle(title)
    fig.tight_layout()
    return fig, table


def normal_force(runs, labels):
    return _time_figure(runs, labels, [(r"F_N", "total aerodynamic normal force")], "F_N [N]",
                        "Normal force over the last wingbeat (paper Fig. 6)")


def modal_forces(runs, labels):
    panels = [(rf"Q\[{k}\]", f"Q_{k}") for k in _modes(runs, r"Q\[\d+\]")]
    return _time_figure(runs, labels, panels, "Q [N/sqrt(kg)]", "Aerodynamic modal forces (paper Fig. 7)")


def force_balance(runs, labels):
    """Per mode: each run's aerodynamic Q_k (solid) and inertial-elastic Q_inertial_k (dashed)."""
    plt = pyplot()
    ks = [k for k in _modes(runs, r"Q\[\d+\]") if any(_column_of(r, rf"Q_inertial\[{k}\]") for r in runs)]
    if not ks:
        return None
    fig, axes = plt.subplots(len(ks), 1, figsize=(6.4, 2.6 * len(ks) + 0.6), sharex=True, squeeze=False)
    table = {}
    for ax, k in zip(axes[:, 0], ks):
        for j, (r, label) in enumerate(zip(runs, labels)):
            s, rows = last_wingbeat(r)
            for pattern, style, what in ((rf"Q\[{k}\]", "-", "aerodynamic"), (rf"Q_inertial\[{k}\]", "--", "inertial-elastic")):
                col = _column_of(r, pattern)
                if not _has(r, col):
                    continue
                y = r.data[rows, r.names.index(col)]
                ax.plot(s, y, style, color=f"C{j}", label=f"{label}, {what}")
                table[f"{label}: t/T [{col}]"] = s
                table[f"{label}: {col}"] = y
        ax.set_ylabel(f"mode {k} [N/sqrt(kg)]")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[-1, 0].set_xlabel("wingbeat fraction t/T")
    fig.suptitle("Aerodynamic and inertial-elastic modal forces (paper Fig. 10)")
    fig.tight_layout()
    return fig, table


def responses(runs, labels):
    ks = _modes(runs, r"q\[\d+\]")
    first = runs[0]

    def scale(pattern, col):
        ref = _column_of(first, pattern)
        if ref is None:
            return 1.0
        _, rows = last_wingbeat(first)
        top = float(np.abs(first.data[rows, first.names.index(ref)]).max())
        return top if top > 0 else 1.0
    return _time_figure(runs, labels, [(rf"q\[{k}\]", f"q_{k} / max |q_{k}| of {labels[0]}") for k in ks],
                        "normalised", "Modal responses (paper Fig. 11)", scale)


def harmonics(runs, labels):
    """|X_n| and phase of each q_k at each order in the runs' summaries, bars grouped by run."""
    plt = pyplot()
    entries = []
    for r, label in zip(runs, labels):
        for name, h in sorted((r.summary.get("harmonics") or {}).items()):
            if re.match(r"^[^.]+\.q\[\d+\]\Z", name):
                for n, v in sorted(h["orders"].items(), key=lambda x: int(x[0])):
                    entries.append((label, name, int(n), v["magnitude"], v["phase"]))
    if not entries:
        return None
    keys = sorted({(name, n) for _, name, n, _, _ in entries})
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    width = 0.8 / len(labels)
    table = {}
    for j, label in enumerate(labels):
        got = {(name, n): (m, p) for lab, name, n, m, p in entries if lab == label}
        x = np.arange(len(keys)) + (j - (len(labels) - 1) / 2) * width
        mags = np.array([got.get(k, (np.nan, np.nan))[0] for k in keys])
        phases = np.array([got.get(k, (np.nan, np.nan))[1] for k in keys])
        ax_m.bar(x, mags, width, label=label, color=f"C{j}")
        ax_p.bar(x, phases, width, color=f"C{j}")
        table[f"{label}: |X_n|"] = mags
        table[f"{label}: phase"] = phases
    ticks = [f"{name.split('.')[-1]} {n}w" for name, n in keys]
    ax_p.set_xticks(np.arange(len(keys)), ticks, fontsize=8)
    ax_m.set_yscale("log")
    ax_m.set_ylabel("|X_n| [m sqrt(kg)]")
    ax_p.set_ylabel("phase [rad]")
    ax_m.legend(fontsize=8)
    for ax in (ax_m, ax_p):
        ax.grid(True, alpha=0.3, axis="y")
    fig.suptitle("Harmonics of the modal responses over the last wingbeat")
    fig.tight_layout()
    return fig, table


FIGURES = {"normal_force": normal_force, "modal_forces": modal_forces, "force_balance": force_balance,
           "responses": responses, "harmonics": harmonics}
CAPTIONS = {
    "normal_force": "Total aerodynamic normal force F_N over the last wingbeat (paper Fig. 6)",
    "modal_forces": "Aerodynamic modal forces Q_k over the last wingbeat (paper Fig. 7)",
    "force_balance": "Aerodynamic (solid) against inertial-elastic (dashed) modal force, per mode (paper Fig. 10)",
    "responses": "Modal responses q_k over the last wingbeat, normalised by the first run's largest (paper Fig. 11)",
    "harmonics": "Magnitude and phase of the harmonics of each modal response q_k",
    "physical": "Tip deflection, elastic twist, lift and horizontal force, aerodynamic and inertial power over "
                "the last wingbeat (one wing)",
    "spanwise": "Normal force of each blade element along the span over half a wingbeat, and the spanwise "
                "force centre r_F (paper Fig. 8)",
}


def run_scenario(run: Run):
    """The scenario a run was made of, loaded again from the tables its summary keeps; refused
    if a file it names changed since (its identity is the run's)."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import ScenarioError, reload_scenario
    try:
        return reload_scenario(run.summary, FlapFsiLibrary())
    except ScenarioError as exc:
        raise FigureError(f"{run.folder}: the physical results need the run's scenario: {exc}") from None


def physical_series(run: Run, scenario=None):
    """``(t/T, series)`` of flapfsi.physical over the run's last wingbeat, from its scenario (the
    one given, which must have the run's identity, else its file loaded again)."""
    from flapfsi.physical import for_scenario
    if scenario is not None and scenario.identity != run.summary.get("identity"):
        raise FigureError(f"{run.folder}: the scenario given is not the one this run was made of")
    section = for_scenario(scenario if scenario is not None else run_scenario(run))
    s, rows = last_wingbeat(run)
    values = {c: run.column(c)[rows] for c in (section.columns if section else []) if c in run.names}
    series = section.series(values) if section else {}
    if not series:
        raise FigureError(f"{run.folder}: no wing forces, power or deformation recorded (record the kinematics, "
                          f"the BET and the structure: [output] record)")
    return s, series


PHYSICAL_PANELS = (   # (series, second series drawn dashed, scale to the unit, y label, title)
    ("tip", None, 1e3, "W [mm]", "tip deflection (the tip chord's point that deflects most)"),
    ("twist", None, 180.0 / np.pi, "theta [deg]", "elastic twist at 90 % span"),
    ("lift", "horizontal", 1e3, "force [mN]", "lift F . up (solid) and horizontal force (dashed), one wing"),
    ("P_aero", "P_inertial", 1e3, "power [mW]", "aerodynamic (solid) and inertial (dashed) power, one wing"),
)


def plot_physical(folders, out: Path, formats=("png",), scenarios=None) -> list[Path]:
    """Tip deflection, twist, lift and horizontal force, aerodynamic and inertial power over the
    last wingbeat, the runs overlaid (``physical.png`` and its CSV); ``scenarios``: the runs'
    scenarios where known (None: loaded again from their files)."""
    runs = [load_run(f) for f in folders]
    labels = _labels(runs)
    data = [physical_series(r, s) for r, s in zip(runs, scenarios or [None] * len(runs))]
    shown = [panel for panel in PHYSICAL_PANELS if any(panel[0] in x for _, x in data)]
    plt = pyplot()
    fig, axes = plt.subplots(len(shown), 1, figsize=(6.4, 2.3 * len(shown) + 0.6), sharex=True, squeeze=False)
    table = {}
    for ax, (key, dashed, scale, ylabel, title) in zip(axes[:, 0], shown):
        for k, ((s, x), label) in enumerate(zip(data, labels)):
            for name, style in ((key, "-"), (dashed, "--")):
                if name is None or name not in x:
                    continue
                ax.plot(s, scale * x[name], style, color=f"C{k}", label=label if style == "-" else None)
                table[f"{label}: t/T [{name}]"] = s
                table[f"{label}: {name} [{ylabel.split('[')[1][:-1]}]"] = scale * x[name]
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("wingbeat fraction t/T")
    fig.suptitle("What the wing does over the last wingbeat")
    fig.tight_layout()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        save_figure(fig, out / f"physical.{fmt}", dpi=120)
        written.append(out / f"physical.{fmt}")
    plt.close(fig)
    written.append(_write_table(out / "physical.csv", table))
    return written
