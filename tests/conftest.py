"""Shared fixtures: FMUs built once per session, into a temporary folder."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmus.build import build_fmus
from fmus.library import DEFAULT_WING, PAPER_TABLE
from fmus.wing import WingModel

REPO = Path(__file__).resolve().parents[1]
TOY_FMUS = Path(__file__).parent / "toy_fmus"


@pytest.fixture(scope="session")
def hawkmoth_fmus(tmp_path_factory) -> dict[str, Path]:
    """The kinematics, BET, table (with the paper's table) and structure FMUs for the shipped wing."""
    return build_fmus(DEFAULT_WING, tmp_path_factory.mktemp("fmus"), table=PAPER_TABLE)


@pytest.fixture(scope="session")
def hawkmoth_wing() -> WingModel:
    return WingModel.load(DEFAULT_WING)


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


@pytest.fixture(scope="session")
def fmus_for(tmp_path_factory):
    """Build FMUs for a WingModel: ``fmus_for(wing, "bet")`` -> path of the .fmu."""
    cache = {}

    def build(wing: WingModel, role: str) -> Path:
        key = (id(wing), role)
        if key not in cache:
            d = tmp_path_factory.mktemp("wingfmu")
            wing.save(d / "wing.npz")
            cache[key] = build_fmus(d / "wing.npz", d, roles=[role])[role]
        return cache[key]

    return build
