"""``flapfsi kinematics ...``: check and plot kinematics, and turn published Fourier coefficients
into a kinematics table (docs/kinematics.md)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flapfsi.fmus.aero_table import TableError
from flapfsi.fmus.kinematics import ANGLES, HARMONICS, FourierKinematics, fourier_table, kinematics_table
from flapfsi.orchestrator.outputs import save_figure, write_atomic
from flapfsi.orchestrator.scenario import ScenarioError, angle, read_toml
from flapfsi.plotting import pyplot


def _radians(file, key, value) -> float:
    if isinstance(value, str):
        r = angle(file, key, value)
        if r is None:
            raise ScenarioError(file, key, f"expected a number of radians or \"<x> deg\", got {value!r}")
        return r
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ScenarioError(file, key, f"expected a number of radians or \"<x> deg\", got {value!r}")
    return float(value)


def fourier_from_file(path) -> FourierKinematics:
    """Published coefficients as a TOML file::

        f = 25.0                                   # Hz
        source = "author, journal, year, table"    # said in the table's header
        [alpha]                                    # and [beta], [gamma]: each optional
        mean = "2 deg"
        harmonics = [["58 deg", 0.0], ["4 deg", "30 deg"]]   # [amplitude, phase] of n = 1, 2, ...

    so that ``eta = mean + sum_n a_n sin(2 pi n f t + phi_n)`` (docs/conventions.md)."""
    file = Path(path)
    data = read_toml(file)
    for key in data:
        if key not in ("f", "source", *ANGLES):
            raise ScenarioError(file, key, f"unknown key; expected f, source, {', '.join(ANGLES)}")
    f = data.get("f")
    if not isinstance(f, int | float) or isinstance(f, bool) or not 0 < f <= 1000:
        raise ScenarioError(file, "f", f"expected the flap frequency in Hz (0 .. 1000), got {f!r}")
    params = {"f": float(f)} | {f"{eta}0": 0.0 for eta in ANGLES}
    for eta in ANGLES:
        table = data.get(eta, {})
        if not isinstance(table, dict) or set(table) - {"mean", "harmonics"}:
            raise ScenarioError(file, f"[{eta}]", "expected a table with mean and harmonics")
        params[f"{eta}_mean"] = _radians(file, f"[{eta}] mean", table.get("mean", 0.0))
        harm = table.get("harmonics", [])
        if not isinstance(harm, list) or len(harm) > HARMONICS:
            raise ScenarioError(file, f"[{eta}] harmonics", f"expected a list of at most {HARMONICS} [amplitude, phase]")
        for n, pair in enumerate(harm, start=1):
            key = f"[{eta}] harmonics[{n}]"
            if not isinstance(pair, list) or len(pair) != 2:
                raise ScenarioError(file, key, f"expected [amplitude, phase], got {pair!r}")
            amp, ph = (f"{eta}0", f"phi_{eta}") if n == 1 else (f"{eta}_{n}", f"phi_{eta}_{n}")
            params[amp], params[ph] = _radians(file, key, pair[0]), _radians(file, key, pair[1])
    return FourierKinematics(params)


def write_kinematics_table(out, k: FourierKinematics, source: str, samples: int = 200) -> Path:
    """One wingbeat of ``k`` as a kinematics table (degrees at ``samples`` fractions)."""
    s, deg = fourier_table(k, samples)
    lines = ["# flapfsi kinematics table: angles in degrees over one wingbeat",
             f"# source: {source}", f"# flap frequency of the coefficients: {k.f:g} Hz",
             "wingbeat_fraction,alpha,beta,gamma"]
    lines += [",".join(repr(float(v)) for v in (si, *row)) for si, row in zip(s, deg)]
    out = Path(out)
    write_atomic(out, "\n".join(lines) + "\n")
    kinematics_table(out, k.f)                  # what was written must read back
    return out


def describe(path, f: float) -> str:
    """What ``flapfsi kinematics check`` prints of a good table."""
    t = kinematics_table(path, f)
    s = t.spline.x[:-1]
    deg = np.degrees(t.spline.y[:-1])
    ranges = ", ".join(f"{eta} {lo:+.4g} .. {hi:+.4g} deg" for eta, lo, hi in zip(ANGLES, deg.min(0), deg.max(0)))
    return f"{path}: ok ({s.size} samples over one wingbeat; {ranges})"


def load_kinematics(path, f: float | None):
    """A kinematics table, a Fourier coefficient file, or a scenario's kinematics driver."""
    path = Path(path)
    if path.suffix == ".csv":
        return kinematics_table(path, f or 25.0), path.name
    data = read_toml(path)
    if "fmus" not in data:
        return fourier_from_file(path), path.name
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from flapfsi.studies.reference import one_way_model
    m = one_way_model(load_scenario(path, FlapFsiLibrary()))
    return m.kinematics, f"{path.name} ({m.instances['kinematics']})"


def plot(kin, label: str, out) -> Path:
    """Angles and Omega over one wingbeat (PNG), the data in a CSV beside it."""
    plt = pyplot()
    T = 1.0 / kin.f
    t = T * np.arange(401) / 400
    angles, Omega, _ = kin.state(t, np)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for name, a in zip(ANGLES, angles):
        axes[0].plot(t / T, np.degrees(a), label=name)
    for i, w in enumerate(Omega):
        axes[1].plot(t / T, w, label=f"Omega_{'xyz'[i]}")
    axes[0].set_ylabel("angle [deg]")
    axes[1].set_ylabel("angular velocity in the wing frame [rad/s]")
    for ax in axes:
        ax.set_xlabel("t / T")
        ax.grid(lw=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{label}: one wingbeat at {kin.f:g} Hz", fontsize=10)
    out = Path(out)
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    data = np.column_stack([t / T, *np.degrees(angles), *Omega])
    np.savetxt(out.with_suffix(".csv"), data, delimiter=",", comments="",
               header="wingbeat_fraction,alpha_deg,beta_deg,gamma_deg,Omega_x,Omega_y,Omega_z")
    return out


__all__ = ["TableError", "describe", "fourier_from_file", "load_kinematics", "plot", "write_kinematics_table"]
