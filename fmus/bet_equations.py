"""The blade-element equations of the paper (Sec. 2.2.1, Eqs. 19-26), one formula a function.

This is the physics to read; ``fmus.bet`` is the fast kernel that evaluates it for every strip and
instant at once, and calls these functions where a formula is applied (it adds only its own
arrangement: per-strip constants worked out once, the velocities as one matrix product, Eqs. 19-21
and 24 combined into one polynomial in sin A). The formulas are those docs/conventions.md decides
where the paper is ambiguous: ``A = atan2(V_z, V_x)``, the added mass of Eq. 25 from the mid-chord
normal acceleration, and the centre of pressure of Eq. 26 from the edge the air meets first.

Every function takes numbers or numpy arrays that broadcast (one strip, or all of them).
``strip_loads_one_instant`` composes them as the paper does, strip after strip, for a reader and
for the test that holds the kernel to them (tests/test_bet.py).
"""
from __future__ import annotations

import math

import numpy as np


def strip_velocity(r, Omega, V_inf=(0.0, 0.0, 0.0), Wd=0.0):
    """The air's velocity relative to the strip at span ``r``, its chordwise ``V_x`` and normal
    ``V_z``: the wing rotating at ``Omega`` about the hinge moves the strip at ``Omega x (0, r,
    0)``; forward flight adds the air's ``V_inf`` (its spanwise part ignored, strip theory); the
    two-way BET subtracts the elastic normal velocity ``Wd``."""
    return r * Omega[2] + V_inf[0], -r * Omega[0] + V_inf[2] - Wd


def angle_of_attack(Vx, Vz, theta=None):
    """Eq. 22, ``A = atan2(V_z, V_x)`` (the sign kept for ``V_x < 0``); two-way, less the elastic
    twist ``theta``, wrapped into [-pi, pi)."""
    A = np.arctan2(Vz, Vx)
    return A if theta is None else wrapped(A - theta)


def wrapped(a):
    """An angle in [-pi, pi)."""
    return np.remainder(a + math.pi, 2.0 * math.pi) - math.pi


def lift_coefficient(CLmax, sin_A, cos_A):
    """Eq. 20, ``C_L = C_L,max sin 2A``."""
    return CLmax * (2.0 * sin_A * cos_A)


def drag_coefficient(CD0, CDmax, sin_A):
    """Eq. 21, ``C_D = C_D,0 + (C_D,max - C_D,0) sin^2 A``."""
    return CD0 + (CDmax - CD0) * (sin_A * sin_A)


def dynamic_pressure_force(rho, c, dr, V2):
    """Eq. 19 per unit coefficient: ``1/2 rho |V|^2 c dr`` (``dL = C_L`` times it, ``dD = C_D``
    times it)."""
    return 0.5 * rho * dr * c * V2


def normal_force(dL, dD, sin_A, cos_A):
    """Eq. 24, ``dF_N = dL cos A + dD sin A``."""
    return dL * cos_A + dD * sin_A


def axial_force(dL, dD, sin_A, cos_A):
    """Eq. 23, ``dF_A = dD cos A - dL sin A``."""
    return dD * cos_A - dL * sin_A


def normal_force_factors(CLmax, CDmax, CD0):
    """Eqs. 19-21 and 24 combined: ``dF_N = 1/2 rho |V|^2 c dr sin A (a + b sin^2 A)`` with
    ``(a, b)`` returned. From ``C_L cos A + C_D sin A = 2 C_L,max sin A cos^2 A + C_D,0 sin A +
    (C_D,max - C_D,0) sin^3 A`` and ``cos^2 A = 1 - sin^2 A``: ``a = C_D,0 + 2 C_L,max``,
    ``b = C_D,max - C_D,0 - 2 C_L,max``."""
    return CD0 + 2.0 * CLmax, CDmax - CD0 - 2.0 * CLmax


def added_mass_factor(rho, c, dr):
    """Eq. 25's ``pi/4 rho c^2 dr``: the added mass of the strip."""
    return (math.pi / 4 * rho * dr) * (c * c)


def added_mass_force(am, r, x_mc, Omega, dOmega, Wdd=0.0):
    """Eq. 25 at mid-chord ``x_mc``: ``dF_AM = am (x_mc dOmega_y - r (dOmega_x + Omega_y
    Omega_z) - Wdd)``, the normal acceleration of the rotating plate at mid-chord and, two-way,
    the elastic one ``Wdd``."""
    return am * (x_mc * dOmega[1]) - am * r * dOmega[0] - am * r * (Omega[1] * Omega[2]) - am * Wdd


def centre_of_pressure(A, Vx):
    """Eq. 26: ``Ahat/4`` with ``Ahat = min(|A|, pi - |A|)``, the centre's chord fraction from the
    edge the air meets first, and that as a fraction ``s_cp`` from the leading edge (the leading
    edge meets it while ``V_x >= 0``). Returns ``(Ahat/4, s_cp)``."""
    A_hat = np.abs(A)
    s_front = 0.25 * np.minimum(A_hat, math.pi - A_hat)
    return s_front, np.where(Vx >= 0.0, s_front, 1.0 - s_front)


def strip_loads_one_instant(r, c, dr, x_le, coef, Omega, dOmega, V_inf=(0.0, 0.0, 0.0), elastic=None):
    """Eqs. 19-26 strip after strip, as the paper writes them: ``{"A", "dL", "dD", "dF_N",
    "dF_A", "dF_AM", "x_cp"}``, each (n_strips,), for strips at ``r`` of chord ``c`` and width
    ``dr`` (leading edge ``x_le``) and one instant. ``elastic``: ``(theta, Wd, Wdd)`` per strip
    (two-way). Away from stroke reversal (``V_x`` not zero) and rest, where the kernel's
    conventions take over."""
    theta, Wd, Wdd = elastic if elastic is not None else (None, 0.0, 0.0)
    out = {k: [] for k in ("A", "dL", "dD", "dF_N", "dF_A", "dF_AM", "x_cp")}
    for i in range(len(r)):
        def pick(x, i=i):                  # strip i's value of a per-strip elastic input
            return x[i] if np.ndim(x) else x
        Vx, Vz = strip_velocity(r[i], Omega, V_inf, pick(Wd))
        A = float(angle_of_attack(Vx, Vz, None if theta is None else pick(theta)))
        sin_A, cos_A = math.sin(A), math.cos(A)
        q = dynamic_pressure_force(coef.rho, c[i], dr, Vx * Vx + Vz * Vz)
        dL = lift_coefficient(coef.CLmax, sin_A, cos_A) * q
        dD = drag_coefficient(coef.CD0, coef.CDmax, sin_A) * q
        am = added_mass_factor(coef.rho, c[i], dr)
        _, s_cp = centre_of_pressure(A, Vx)
        for key, value in (("A", A), ("dL", dL), ("dD", dD), ("dF_N", normal_force(dL, dD, sin_A, cos_A)),
                           ("dF_A", axial_force(dL, dD, sin_A, cos_A)),
                           ("dF_AM", added_mass_force(am, r[i], x_le[i] + 0.5 * c[i], Omega, dOmega, pick(Wdd))),
                           ("x_cp", x_le[i] + float(s_cp) * c[i])):
            out[key].append(float(value))
    return {k: np.array(v) for k, v in out.items()}
