"""A hawkmoth-like wing with assumed mode shapes (a stand-in until the plate FE model).

Planform (Table 1: span 54 mm, area 867 mm^2): straight leading edge on the pitch axis
(``x_le = 0``) and a beta-like chord ``c(s) = C (s + 0.08) (1.15 - s)^1.44`` with ``s = y/R``,
scaled to the area. Structural nodes form a 31 x 9 grid (span x chord) with the mass (47 mg)
lumped by the trapezoid rule of a uniform plate. Assumed modes, Gram-Schmidt mass-normalised:
  1 bending  ``phi_1 ~ -s^2``                  (signs chosen so that a_1, a_2 have the paper's signs)
  2 torsion  ``phi_2 ~ -s (x - 0.3 c(y))``     (nodal line near 30 % chord)
with f_1 = 59 Hz, f_2 = 75 Hz and zeta = 0.05.
"""
from __future__ import annotations

import numpy as np

from .wing import WingModel

SPAN = 0.054          # m
AREA = 867e-6         # m^2
MASS = 47e-6          # kg
F_N = (59.0, 75.0)    # Hz
ZETA = (0.05, 0.05)


def _chord_shape(s):
    return (s + 0.08) * (1.15 - s) ** 1.44


def hawkmoth_planform(n_stations: int = 61):
    """Outline stations ``(y, x_le, x_te)`` with the span and area of Table 1."""
    y = np.linspace(0.0, SPAN, n_stations)
    fine = np.linspace(0.0, 1.0, 20001)
    scale = AREA / (SPAN * np.trapezoid(_chord_shape(fine), fine))
    chord = scale * _chord_shape(y / SPAN)
    # Rescale so that the piecewise-linear outline has exactly the target area.
    chord *= AREA / np.trapezoid(chord, y)
    return y, np.zeros_like(y), chord


def assumed_mode_wing(n_span: int = 31, n_chord: int = 9) -> WingModel:
    py, pxl, pxt = hawkmoth_planform()
    ys = np.linspace(0.0, SPAN, n_span)
    ss = np.linspace(0.0, 1.0, n_chord)
    Y, S = np.meshgrid(ys, ss, indexing="ij")
    xl = np.interp(Y, py, pxl)
    c = np.interp(Y, py, pxt) - xl
    X = xl + S * c
    # Trapezoid weights in (y, s); the plate element is c(y) dy ds.
    wy = np.full(n_span, ys[1] - ys[0]); wy[[0, -1]] *= 0.5
    ws = np.full(n_chord, ss[1] - ss[0]); ws[[0, -1]] *= 0.5
    dm = (wy[:, None] * ws[None, :] * c).ravel()
    dm *= MASS / dm.sum()
    x, y = X.ravel(), Y.ravel()
    s = y / SPAN
    shapes = [-(s ** 2), -s * (x - 0.3 * c.ravel())]
    modes = []
    for psi in shapes:
        for prev in modes:
            psi = psi - np.sum(psi * prev * dm) * prev
        modes.append(psi / np.sqrt(np.sum(psi * psi * dm)))
    return WingModel.from_arrays(dict(
        planform_y=py, planform_x_le=pxl, planform_x_te=pxt, x=x, y=y, dm=dm,
        phi=np.column_stack(modes), f_n=np.array(F_N), zeta=np.array(ZETA),
        name=np.str_("hawkmoth-assumed-modes"),
        source=np.str_("fmus.assumed_wing.assumed_mode_wing(): hawkmoth-like planform, "
                       "assumed bending and torsion shapes")), origin="assumed_mode_wing()")
