"""Rigid-body flapping kinematics: harmonic roll, pitch and yaw, and Eq. 1.

Roll ``alpha`` about X, then pitch ``beta`` about y'', then yaw ``gamma`` about z'.
``Omega`` is the angular velocity of the wing frame in wing-frame components (Eq. 1);
``dOmega`` is its exact time derivative (no finite differences).

Every function takes scalars (with ``math``, fast in the FMU) or, with ``xp=numpy``, arrays of
instants (for the periodic analyses).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class HarmonicKinematics:
    """``eta(t) = eta0 * sin(2*pi*f*t + phi_eta)`` for each of roll, pitch and yaw."""

    f: float = 25.0
    alpha0: float = math.radians(60.0)
    beta0: float = math.radians(45.0)
    gamma0: float = 0.0
    phi_alpha: float = 0.0
    phi_beta: float = math.pi / 2
    phi_gamma: float = 0.0

    def angles(self, t, xp=math) -> tuple[tuple, ...]:
        """Angles, rates and accelerations of (alpha, beta, gamma) at time ``t``."""
        w = TWO_PI * self.f
        out = []
        for amp, phase in ((self.alpha0, self.phi_alpha),
                           (self.beta0, self.phi_beta),
                           (self.gamma0, self.phi_gamma)):
            s, c = xp.sin(w * t + phase), xp.cos(w * t + phase)
            out.append((amp * s, amp * w * c, -amp * w * w * s))
        (a, da, dda), (b, db, ddb), (g, dg, ddg) = out
        return (a, b, g), (da, db, dg), (dda, ddb, ddg)

    def state(self, t, xp=math):
        """``(angles, Omega, dOmega)`` at time ``t``."""
        angles, rates, accels = self.angles(t, xp)
        return angles, angular_velocity(angles, rates, xp), angular_acceleration(angles, rates, accels, xp)


def angular_velocity(angles, rates, xp=math) -> tuple:
    """Eq. 1: wing-frame components of the angular velocity."""
    _, b, g = angles
    da, db, dg = rates
    cb, sb, cg, sg = xp.cos(b), xp.sin(b), xp.cos(g), xp.sin(g)
    return (da * cb * cg + db * sg,
            db * cg - da * cb * sg,
            dg + da * sb)


def angular_acceleration(angles, rates, accels, xp=math) -> tuple:
    """Time derivative of Eq. 1 (chain rule on the angles)."""
    _, b, g = angles
    da, db, dg = rates
    dda, ddb, ddg = accels
    cb, sb, cg, sg = xp.cos(b), xp.sin(b), xp.cos(g), xp.sin(g)
    return (dda * cb * cg - da * db * sb * cg - da * dg * cb * sg + ddb * sg + db * dg * cg,
            ddb * cg - db * dg * sg - dda * cb * sg + da * db * sb * sg - da * dg * cb * cg,
            ddg + dda * sb + da * db * cb)
