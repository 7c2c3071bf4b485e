"""``flapfsi analyze``, ``flapfsi stability-map`` and ``flapfsi accuracy``: reports of the
periodic analyses (flapfsi.studies.analysis) and of the co-simulation's accuracy (flapfsi.studies.accuracy)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from flapfsi.orchestrator.outputs import save_figure, write_atomic
from flapfsi.orchestrator.scenario import Scenario
from flapfsi.plotting import pyplot
from flapfsi.studies.accuracy import reference_harmonics
from flapfsi.studies.analysis import floquet, harmonics_of, kinematics_parameters, periodic_solution, stability_map
from flapfsi.studies.reference import NotOneWayScenario, one_way_model

CONVERGENCE = (1, 2, 3, 4, 5, 6, 7, 9, 11)


def analyze(sc: Scenario, n_harmonics: int = 5) -> dict:
    """Harmonic balance (with its convergence in N) against the time-domain steady state, and
    the Floquet verdict of every mode."""
    m = one_way_model(sc)
    if m.two_way:
        raise NotOneWayScenario(f"{sc.file}: harmonic balance and Floquet analyse Eq. 18 with the "
                                "one-way forcing; this scenario is two-way (use flapfsi reference)")
    ref = reference_harmonics(sc)
    modes = {}
    solutions = {N: periodic_solution(m, N) for N in sorted(set(CONVERGENCE) | {n_harmonics})}
    for k in range(m.wing.n_modes):
        rows = []
        for N, sol in solutions.items():
            X = {n: (2 * sol[k][N + n] if n <= N else 0j) for n in (1, 3)}
            diff = {str(n): float(abs(X[n] - ref[k][n]) / abs(ref[k][n])) for n in (1, 3)}
            rows.append({"harmonics": N, "relative_difference": diff})
        hb = harmonics_of(solutions[n_harmonics][k], n_harmonics)
        td = {str(n): {"magnitude": float(abs(ref[k][n])), "phase": float(np.angle(ref[k][n]))} for n in (1, 3)}
        modes[str(k + 1)] = {"harmonic_balance": hb, "time_domain": td,
                             "relative_difference": next(r["relative_difference"] for r in rows
                                                         if r["harmonics"] == n_harmonics),
                             "convergence": rows}
    stability = floquet(m)
    return {"scenario": str(sc.file), "harmonics": n_harmonics, "flap_frequency": m.kinematics.f,
            "modes": modes, "floquet": stability,
            "stable": all(s["verdict"] == "stable" for s in stability)}


def format_analysis(a: dict) -> str:
    N = a["harmonics"]
    lines = [f"{a['scenario']}: periodic steady state of Eq. 18 by harmonic balance ({N} harmonics)",
             "  mode  n     |X_n| HB   |X_n| time domain   phase HB   phase t.d.   difference"]
    for k, mode in a["modes"].items():
        for n in ("1", "3"):
            hb, td = mode["harmonic_balance"]["orders"][n], mode["time_domain"][n]
            lines.append(f"  {k:>4} {n:>2} {hb['magnitude']:>12.5g} {td['magnitude']:>18.5g} "
                         f"{hb['phase']:>10.4f} {td['phase']:>12.4f} {100 * mode['relative_difference'][n]:>11.4f} %")
    lines.append("  convergence in the number of harmonics (worst difference over modes and w, 3w):")
    by_n = {}
    for mode in a["modes"].values():
        for r in mode["convergence"]:
            by_n[r["harmonics"]] = max(by_n.get(r["harmonics"], 0.0), *r["relative_difference"].values())
    lines.append("    " + "  ".join(f"N={n}: {100 * d:.3g} %" for n, d in by_n.items()))
    lines.append("  Floquet stability over one wingbeat (multipliers of the homogeneous Eq. 18):")
    for f in a["floquet"]:
        lines.append(f"    mode {f['mode']}: max |multiplier| {f['spectral_radius']:.4f}, "
                     f"mean stiffness {f['mean_stiffness']:.4g} 1/s^2: {f['verdict']}")
    return "\n".join(lines)


def write_analysis(a: dict, out: Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "analysis.json"
    write_atomic(path, json.dumps(a, indent=2) + "\n")
    return path


def parse_axis(text: str) -> tuple[str, np.ndarray, bool]:
    """``NAME=START:STOP:COUNT[:deg]`` -> (name, values in SI, given in degrees)."""
    name, eq, spec = text.partition("=")
    parts = spec.split(":")
    if not eq or len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "deg"):
        raise ValueError(f"{text!r}: expected NAME=START:STOP:COUNT or NAME=START:STOP:COUNT:deg")
    try:
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ValueError(f"{text!r}: START and STOP must be numbers and COUNT a whole number") from None
    if n < 2:
        raise ValueError(f"{text!r}: COUNT must be at least 2")
    deg = len(parts) == 4
    values = np.linspace(a, b, n)
    return name, (np.radians(values) if deg else values), deg


def map_stability(sc: Scenario, x: str, y: str, out: Path, steps: int = 600) -> dict:
    plt = pyplot()
    m = one_way_model(sc)
    (xn, xs, xdeg), (yn, ys, ydeg) = parse_axis(x), parse_axis(y)
    rho = stability_map(m, (xn, xs), (yn, ys), steps=steps)
    n = rho.shape[2]
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.2), constrained_layout=True, squeeze=False)
    X = np.degrees(xs) if xdeg else xs
    Y = np.degrees(ys) if ydeg else ys
    here = []
    for name, deg in ((xn, xdeg), (yn, ydeg)):
        role, _, par = name.partition(".")
        value = kinematics_parameters(m.kinematics)[par] if role == "kinematics" else getattr(m, par.split("[")[0])[0]
        here.append(math.degrees(value) if deg else value)
    for k in range(n):
        ax = axes[0, k]
        pc = ax.pcolormesh(X, Y, np.log10(rho[:, :, k]), cmap="coolwarm", vmin=-1.5, vmax=1.5, shading="auto")
        ax.contour(X, Y, rho[:, :, k], levels=[1.0], colors="k", linewidths=1.2)
        ax.plot(*here, "k*", ms=10, label="scenario")
        ax.set_title(f"mode {k + 1} ({m.f_n[k]:.4g} Hz, zeta {m.zeta[k]:.3g})")
        ax.set_xlabel(xn + (" [deg]" if xdeg else ""))
        ax.set_ylabel(yn + (" [deg]" if ydeg else ""))
        ax.legend(loc="upper right", fontsize=8)
        fig.colorbar(pc, ax=ax, label="log10 max |Floquet multiplier|  (> 0: unstable)")
    fig.suptitle(f"{Path(sc.file).name}: stability of Eq. 18 (black: |multiplier| = 1)", fontsize=10)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return {"x": xn, "y": yn, "unstable_fraction": [float((rho[:, :, k] > 1).mean()) for k in range(n)],
            "png": str(out)}
