"""The spanwise load of a run (paper Fig. 8, ``flapfsi plot --spanwise``), beside a UVLM table's."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flapfsi.figures import FigureError, _write_table, last_wingbeat, load_run
from flapfsi.fmus.aero_models import spanwise_force_centre
from flapfsi.orchestrator.outputs import save_figure
from flapfsi.plotting import pyplot


def _overlay_uvlm(ax, path, fractions, r_bet, table, plt) -> None:
    """A UVLM table's spanwise load at the BET's plotted instants (nearest table instant), per
    BET strip width, and its force centre."""
    from flapfsi.tables import table_spanwise_load
    frac, r, dF = table_spanwise_load(path)
    scale = (r_bet[1] - r_bet[0]) / (r[1] - r[0]) if r.size > 1 and r_bet.size > 1 else 1.0
    cmap = plt.get_cmap("Reds_r")
    for j, f in enumerate(fractions):
        i = int(np.argmin(np.abs((frac - f + 0.5) % 1.0 - 0.5)))
        ax.plot(100 * r, scale * dF[i], color=cmap(0.85 * j / max(len(fractions) - 1, 1)), ls=":", lw=1.2,
                label="UVLM" if j == 0 else None)
        table[f"UVLM dF_N [N] per strip width at t/T = {frac[i]:.4f}"] = scale * dF[i]
    r_F = spanwise_force_centre(r, dF)
    if r_F is None:
        raise FigureError(f"{path}: the table carries no normal force: it has no spanwise force centre")
    ax.axvline(100 * r_F, color="tab:red", ls="--", lw=1, label=f"UVLM r_F = {100 * r_F:.2f} cm")
    table["UVLM r [m]"] = r
    table["UVLM r_F [m] (time-averaged)"] = np.array([r_F])


def plot_spanwise(folder, out: Path, formats=("png",), lines: int = 11, uvlm=None) -> list[Path]:
    """Fig. 8: ``dF_N(r)`` over the first half of the last wingbeat, dark (its start) to light (its
    end), and the time-averaged spanwise force centre over the whole last wingbeat; with ``uvlm``
    (a distributed table of flapfsi table from-uvlm) its spanwise load beside, in red, per unit
    span like the BET's per strip (scaled by strip width over panel width)."""
    run = load_run(folder)
    dF_cols, r_cols = run.matching(r"dF_N\[\d+\]"), run.matching(r"r\[\d+\]")
    if not dF_cols or len(dF_cols) != len(r_cols):
        raise FigureError(f"{run.folder}: no spanwise load recorded (aero.dF_N[k], aero.r[k]): run a scenario whose "
                          f"BET is the spanwise one, fmu = \"bet_spanwise\" (scenarios/hover_spanwise.toml)")
    s, rows = last_wingbeat(run)
    dF = run.data[rows][:, [run.names.index(c) for c in dF_cols]]
    r = run.data[rows][-1, [run.names.index(c) for c in r_cols]]
    r_F = spanwise_force_centre(r, dF)
    if r_F is None:
        raise FigureError(f"{run.folder}: no strip carries a normal force over the last wingbeat (vacuum?): "
                          f"there is no spanwise load to draw")
    half = np.flatnonzero(s <= 0.5 + 1e-12)
    picks = half[np.unique(np.round(np.linspace(0, half.size - 1, lines)).astype(int))]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    cmap = plt.get_cmap("Blues_r")
    table = {"r [m]": r}
    for j, i in enumerate(picks):
        ax.plot(100 * r, dF[i], color=cmap(0.85 * j / max(len(picks) - 1, 1)), label=f"t/T = {s[i]:.2f}")
        table[f"dF_N [N] at t/T = {s[i]:.4f}"] = dF[i]
    ax.axvline(100 * r_F, color="k", ls="--", lw=1, label=f"r_F = {100 * r_F:.2f} cm (mean)")
    table["r_F [m] (time-averaged)"] = np.array([r_F])
    if uvlm is not None:
        _overlay_uvlm(ax, uvlm, s[picks], r, table, plt)
    ax.set_xlabel("spanwise position r [cm]")
    ax.set_ylabel("dF_N [N]")
    ax.set_title(f"{run.label}\nelemental normal force over a half wingbeat (paper Fig. 8)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        path = out / f"spanwise.{fmt}"
        save_figure(fig, path, dpi=120)
        written.append(path)
    plt.close(fig)
    written.append(_write_table(out / "spanwise.csv", table))
    return written
