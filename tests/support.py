"""What several test modules share: paths, a wing made to order, BET strips by hand, and an FMU
instance whose log can be read. (Test modules import this, never each other.)"""
from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Slave

from flapfsi.fmus.wing import WingModel

REPO = Path(__file__).resolve().parents[1]
TOY_FMUS = Path(__file__).parent / "toy_fmus"
RHO, CLMAX, CDMAX, CD0 = 1.2, 1.68, 3.06, 0.07


def plate_wing(y_root, y_tip, x_le, x_te, modes, n_span=11, n_chord=5, f_n=None, zeta=None):
    """A wing file with a trapezoidal planform and the given mode shapes (functions of x, y),
    Gram-Schmidt mass-normalised on a grid of nodes with unit mass in all."""
    py = np.array([y_root, y_tip])
    pxl, pxt = np.array(x_le, dtype=float), np.array(x_te, dtype=float)
    ys = np.linspace(y_root, y_tip, n_span)
    s = np.linspace(0.0, 1.0, n_chord)
    Y, S = np.meshgrid(ys, s, indexing="ij")
    XL, XT = np.interp(Y, py, pxl), np.interp(Y, py, pxt)
    X = XL + S * (XT - XL)
    x, y = X.ravel(), Y.ravel()
    dm = np.full(x.size, 1e-3 / x.size)
    shapes = []
    for f in modes:
        psi = f(x, y)
        for prev in shapes:
            psi = psi - np.sum(psi * prev * dm) * prev
        shapes.append(psi / np.sqrt(np.sum(psi * psi * dm)))
    n = len(modes)
    return WingModel.from_arrays(dict(
        planform_y=py, planform_x_le=pxl, planform_x_te=pxt, x=x, y=y, dm=dm,
        phi=np.column_stack(shapes), f_n=np.array(f_n or [60.0 + 15 * k for k in range(n)]),
        zeta=np.array(zeta or [0.05] * n)))


def linear_modes(wing):
    """Exact (c0, c1, c2) of each mode phi = c0 + c1 x + c2 y, fitted to the node values."""
    A = np.column_stack([np.ones_like(wing.x), wing.x, wing.y])
    coeffs, *_ = np.linalg.lstsq(A, wing.phi, rcond=None)
    assert np.abs(A @ coeffs - wing.phi).max() < 1e-9 * np.abs(wing.phi).max()
    return coeffs.T


def hand_strip(r, dr, x_le, x_te, Omega, dOmega, rho=RHO, V_inf=(0.0, 0.0, 0.0)):
    """One blade element by hand, in the order of Sec. 2.2.1 (scalar math only); ``V_inf`` is the
    air's velocity relative to the hinge in the wing frame (forward flight)."""
    Ox, Oy, Oz = Omega
    dOx, dOy, _ = dOmega
    c = x_te - x_le
    x_mc = 0.5 * (x_le + x_te)
    Vx, Vz = r * Oz + V_inf[0], -r * Ox + V_inf[2]
    A = math.atan2(Vz, Vx)
    V2 = Vx ** 2 + Vz ** 2
    CL = CLMAX * math.sin(2 * A)
    CD = (CDMAX + CD0) / 2 - (CDMAX - CD0) / 2 * math.cos(2 * A)
    q = 0.5 * rho * V2 * c * dr
    dL, dD = CL * q, CD * q
    dFN = dD * math.sin(A) + dL * math.cos(A)
    dFAM = (-(math.pi / 4) * rho * c ** 2 * r * (dOx + Oy * Oz) * dr
            + (math.pi / 4) * rho * c ** 2 * x_mc * dOy * dr)
    Ahat = min(abs(A), math.pi - abs(A))
    x_cp = x_le + c * Ahat / 4 if Vx >= 0 else x_te - c * Ahat / 4
    return dict(A=A, dL=dL, dD=dD, dFN=dFN, dFAM=dFAM, x_cp=x_cp)



def logging_slave(fmu, unzipped_dir, name="s", initialise=True):
    """An instantiated FMU2Slave whose log lines land in the returned list as (status, text),
    with the value references by name; set up and initialised unless ``initialise`` is false."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    log = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, cat, text: log.append((status, text.decode())))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    md = fmpy.read_model_description(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipped_dir), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    s.instantiate(callbacks=cb, loggingOn=True)
    s._keep = cb                                  # the callbacks must outlive the instance
    if initialise:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
    return s, log, {v.name: v.valueReference for v in md.modelVariables}


def second_wing(tmp_path):
    """A tapered plate with assumed modes (bending, torsion about an axis at 40 % chord),
    independent of the hawkmoth code; 30 mg over 540 mm^2."""
    wing = plate_wing(0.001, 0.046, [-0.004, -0.001], [0.013, 0.006],
                      [lambda x, y: (y - 0.001) ** 2, lambda x, y: (x - 0.3 * 0.012 + 0.002) * (y - 0.001)],
                      n_span=15, n_chord=7, f_n=[48.0, 90.0], zeta=[0.04, 0.06])
    a = {k: getattr(wing, k) for k in ("planform_y", "planform_x_le", "planform_x_te", "x", "y", "f_n", "zeta")}
    a["dm"] = wing.dm * 0.03                  # 30 mg: modes renormalised to the masses
    a["phi"] = wing.phi / math.sqrt(0.03)
    path = tmp_path / "tapered.npz"
    np.savez(path, **a)
    return path


SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def scenario_copy(tmp_path, name: str, wing: str = "hawkmoth", **replace) -> Path:
    """``scenarios/<name>.toml`` written into ``tmp_path`` with its wing path made absolute, on the
    shipped hawkmoth wing or on ``second_wing`` ("tapered"); ``replace``: old text -> new text."""
    text = (SCENARIOS / f"{name}.toml").read_text().replace("wings/", str(SCENARIOS / "wings") + "/")
    if wing == "tapered":
        text = text.replace(str(SCENARIOS / "wings" / "hawkmoth.npz"), str(second_wing(tmp_path)))
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}_{wing}.toml"
    path.write_text(text)
    return path


def million_case_sweep(tmp_path) -> Path:
    """A factorial sweep file of 10^6 cases (three parameters of 100 values) on an empty base."""
    (tmp_path / "base.toml").write_text("")
    values = ", ".join(str(v) for v in range(100))
    path = tmp_path / "big.toml"
    path.write_text(f'base = "base.toml"\n[sweep]\nmode = "factorial"\n[sweep.parameters]\n'
                    f'"a.x" = [{values}]\n"a.y" = [{values}]\n"a.z" = [{values}]\n')
    return path
