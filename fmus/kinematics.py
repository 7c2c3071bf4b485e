"""Rigid-body flapping kinematics: roll, pitch and yaw as Fourier series or a measured table; Eq. 1.

Roll ``alpha`` about X, then pitch ``beta`` about y'', then yaw ``gamma`` about z'.
``Omega`` is the angular velocity of the wing frame in wing-frame components (Eq. 1);
``dOmega`` is its exact time derivative (no finite differences). Forward flight: the hinge moves
at ``U`` (XYZ) through still air, which the wing sees as ``V_inf = -R^T U`` (docs/conventions.md).

Every function takes scalars (with ``math``, fast in the FMU) or, with ``xp=numpy``, arrays of
instants (for the periodic analyses).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .aero_table import TableError, read_csv_table
from .spline import PeriodicCubicSpline

TWO_PI = 2.0 * math.pi
ANGLES = ("alpha", "beta", "gamma")
HARMONICS = 8                 # harmonics per angle the kinematics driver FMU takes


def series(f, mean, amplitudes, phases, t, xp=math):
    """``eta = mean + sum_n a_n sin(2 pi n f t + phi_n)``, its rate and acceleration, at ``t``.
    The first harmonic is evaluated first and alone when the rest are zero, so that the paper's
    one-sine kinematics are bit for bit what they were."""
    w = TWO_PI * f
    a1, p1 = amplitudes[0], phases[0]
    s, c = xp.sin(w * t + p1), xp.cos(w * t + p1)
    value, rate, accel = a1 * s, a1 * w * c, -a1 * w * w * s
    for n, (a, p) in enumerate(zip(amplitudes[1:], phases[1:]), start=2):
        if a:
            wn = n * w
            s, c = xp.sin(wn * t + p), xp.cos(wn * t + p)
            value, rate, accel = value + a * s, rate + a * wn * c, accel - a * wn * wn * s
    return (value + mean if mean else value), rate, accel


@dataclass(frozen=True)
class HarmonicKinematics:
    """``eta(t) = eta0 * sin(2*pi*f*t + phi_eta)`` for each of roll, pitch and yaw (Table 3)."""

    f: float = 25.0
    alpha0: float = math.radians(60.0)
    beta0: float = math.radians(45.0)
    gamma0: float = 0.0
    phi_alpha: float = 0.0
    phi_beta: float = math.pi / 2
    phi_gamma: float = 0.0

    def angles(self, t, xp=math) -> tuple[tuple, ...]:
        """Angles, rates and accelerations of (alpha, beta, gamma) at time ``t``."""
        out = [series(self.f, 0.0, (amp,), (phase,), t, xp) for amp, phase in
               ((self.alpha0, self.phi_alpha), (self.beta0, self.phi_beta), (self.gamma0, self.phi_gamma))]
        (a, da, dda), (b, db, ddb), (g, dg, ddg) = out
        return (a, b, g), (da, db, dg), (dda, ddb, ddg)

    def state(self, t, xp=math):
        """``(angles, Omega, dOmega)`` at time ``t``."""
        angles, rates, accels = self.angles(t, xp)
        return angles, angular_velocity(angles, rates, xp), angular_acceleration(angles, rates, accels, xp)


@dataclass(frozen=True)
class FourierKinematics:
    """Each angle a mean plus harmonics: ``parameters`` are the kinematics driver FMU's
    (``f``; per angle ``<eta>_mean``, ``<eta>0``/``phi_<eta>`` for the first harmonic and
    ``<eta>_<n>``/``phi_<eta>_<n>`` for the n-th, n = 2..HARMONICS)."""

    parameters: dict = field(default_factory=dict)

    def __post_init__(self):
        p = dict(default_parameters())
        unknown = set(self.parameters) - set(p)
        if unknown:
            raise ValueError(f"unknown kinematics parameter(s) {', '.join(sorted(unknown))}")
        p.update(self.parameters)
        object.__setattr__(self, "parameters", p)
        object.__setattr__(self, "_terms", tuple(
            (p[f"{eta}_mean"], *_trimmed(tuple(p[_amp(eta, n)] for n in range(1, HARMONICS + 1)),
                                         tuple(p[_phase(eta, n)] for n in range(1, HARMONICS + 1))))
            for eta in ANGLES))

    @property
    def f(self) -> float:
        return self.parameters["f"]

    def with_parameter(self, name: str, value: float) -> FourierKinematics:
        return replace(self, parameters={**self.parameters, name: value})

    def angles(self, t, xp=math) -> tuple[tuple, ...]:
        out = [series(self.f, mean, amps, phases, t, xp) for mean, amps, phases in self._terms]
        (a, da, dda), (b, db, ddb), (g, dg, ddg) = out
        return (a, b, g), (da, db, dg), (dda, ddb, ddg)

    state = HarmonicKinematics.state


def _trimmed(amplitudes: tuple, phases: tuple) -> tuple[tuple, tuple]:
    """The harmonics up to the last with a non-zero amplitude (at least the first): the zero
    ones after it add nothing, and skipping them saves the FMU a loop per angle and step."""
    n = max([1] + [i + 1 for i, a in enumerate(amplitudes) if a])
    return amplitudes[:n], phases[:n]


def _amp(eta: str, n: int) -> str:
    return f"{eta}0" if n == 1 else f"{eta}_{n}"


def _phase(eta: str, n: int) -> str:
    return f"phi_{eta}" if n == 1 else f"phi_{eta}_{n}"


def default_parameters() -> dict:
    """The kinematics driver's parameters and their defaults: Table 3's hover, nothing else."""
    hover = HarmonicKinematics()
    out = {"f": hover.f}
    for eta in ANGLES:
        out[f"{eta}_mean"] = 0.0
        for n in range(1, HARMONICS + 1):
            out[_amp(eta, n)] = getattr(hover, f"{eta}0") if n == 1 else 0.0
            out[_phase(eta, n)] = getattr(hover, f"phi_{eta}") if n == 1 else 0.0
    return out


@dataclass(frozen=True)
class TableKinematics:
    """Measured kinematics: angles in degrees at wingbeat fractions, a periodic cubic spline in
    ``s = f t mod 1``; rates from the spline's exact derivatives (``d/dt = f d/ds``)."""

    f: float
    spline: object          # PeriodicCubicSpline of the three angles in radians against s
    source: str = ""

    def angles(self, t, xp=math) -> tuple[tuple, ...]:
        s = np.mod(np.asarray(t, dtype=float) * self.f, 1.0)
        value, d1, d2 = self.spline.evaluate(s)
        rate, accel = d1 * self.f, d2 * (self.f * self.f)
        if xp is math:
            return tuple(map(float, value)), tuple(map(float, rate)), tuple(map(float, accel))
        return tuple(value.T), tuple(rate.T), tuple(accel.T)

    state = HarmonicKinematics.state

    def with_parameter(self, name: str, value: float) -> TableKinematics:
        if name != "f":
            raise ValueError(f"{name!r}: a kinematics table's only parameter is f")
        return replace(self, f=value)


def rotation(angles) -> np.ndarray:
    """``R = R_X(alpha) R_y(beta) R_z(gamma)``: wing-frame components to XYZ."""
    a, b, g = angles
    ca, sa, cb, sb, cg, sg = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(g), math.sin(g)
    return np.array([[cb * cg, -cb * sg, sb],
                     [sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb],
                     [-ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb]])


def air_velocity(angles, U) -> tuple[float, float, float]:
    """``V_inf = -R^T U``: the still air's velocity relative to the hinge, in the wing frame."""
    if not any(U):
        return (0.0, 0.0, 0.0)
    v = -(rotation(angles).T @ np.asarray(U, dtype=float))
    return float(v[0]), float(v[1]), float(v[2])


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


KINEMATICS_COLUMNS = ("wingbeat_fraction", "alpha", "beta", "gamma")
MIN_SAMPLES = 8               # per wingbeat: fewer cannot describe a stroke
MAX_ANGLE_DEG = 360.0         # an angle of a kinematics table: the parameters allow mean + amplitude of 2 pi
WRAP_JUMP = 5.0               # a jump across the wingbeat's end this many times the largest step: not periodic


def kinematics_table(path, f: float) -> TableKinematics:
    """A kinematics table (docs/conventions.md): ``wingbeat_fraction,alpha,beta,gamma`` in degrees,
    fractions increasing in [0, 1), one periodic wingbeat. TableError names what is wrong."""
    header, columns, rows = read_csv_table(path, header_keys=("description", "source", "units"))
    missing = [c for c in KINEMATICS_COLUMNS if c not in columns]
    if missing:
        raise TableError(path, f"missing column; expected {','.join(KINEMATICS_COLUMNS)} (angles in degrees)",
                         column=missing[0])
    data = np.array([[values[columns.index(c)] for c in KINEMATICS_COLUMNS] for _, values in rows])
    lines = [lineno for lineno, _ in rows]
    s, deg = data[:, 0], data[:, 1:]
    if s.size < MIN_SAMPLES:
        raise TableError(path, f"{s.size} samples: a wingbeat needs at least {MIN_SAMPLES}")
    step = np.diff(s)
    if np.any(step <= 0):
        j = int(np.argmax(step <= 0)) + 1
        raise TableError(path, "wingbeat fractions are not increasing", row=lines[j], column="wingbeat_fraction")
    if s[0] < 0 or s[-1] >= 1:
        j = 0 if s[0] < 0 else s.size - 1
        raise TableError(path, f"fraction {s[j]:g} outside [0, 1): one wingbeat, without repeating 0 at 1",
                         row=lines[j], column="wingbeat_fraction")
    units = header.get("units", "").strip().lower()
    if units not in ("", "deg", "degree", "degrees"):
        raise TableError(path, "'# units:' must be degrees (the angles of a kinematics table are in degrees)",
                         row=header.lines.get("units"))
    if not units and np.abs(deg).max() <= math.pi and np.ptp(deg, axis=0).max() > 0.1:
        raise TableError(path, f"every angle lies within +-{math.pi:.4g}: these look like radians; the table "
                         f"is in degrees (if these small angles are degrees, say so with a '# units: degrees' line)",
                         column="alpha")
    if np.abs(deg).max() > MAX_ANGLE_DEG:
        i, j = np.unravel_index(int(np.argmax(np.abs(deg))), deg.shape)
        raise TableError(path, f"{deg[i, j]:.6g} deg: beyond +-{MAX_ANGLE_DEG:g} deg, more than a wing turns",
                         row=lines[i], column=KINEMATICS_COLUMNS[j + 1])
    for j, name in enumerate(("alpha", "beta", "gamma")):
        inner = np.abs(np.diff(deg[:, j])).max()
        wrap = abs(deg[0, j] - deg[-1, j])
        if wrap > WRAP_JUMP * max(inner, 1e-9) and wrap > 1.0:
            raise TableError(path, f"not periodic: {name} jumps from {deg[-1, j]:.4g} to {deg[0, j]:.4g} deg across the "
                             f"end of the wingbeat (the largest step inside is {inner:.3g} deg)", column=name)
    spline = PeriodicCubicSpline(np.r_[s, s[0] + 1.0], np.radians(np.vstack([deg, deg[:1]])))
    return TableKinematics(f=f, spline=spline, source=header.get("source", "") or str(path))


def fourier_table(k: FourierKinematics, samples: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """``(fractions, degrees)`` of Fourier kinematics over one wingbeat: the converter from
    published coefficients to a table."""
    s = np.arange(samples) / samples
    angles, _, _ = k.angles(s / k.f, np)
    return s, np.degrees(np.column_stack(angles))
