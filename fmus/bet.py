"""Blade-element aerodynamics (Sec. 2.2.1, Eqs. 19-26) and its modal projection (Eq. 16): the
fast kernel, every strip and instant at once.

The equations are in ``fmus.bet_equations``, one formula a function, and are read there; this
module applies them (its per-strip constants are those functions evaluated once, its velocities
one matrix product built from ``strip_velocity`` and ``added_mass_force``) and adds what the
paper leaves open, as docs/conventions.md decides: stroke reversal and rest, the chordwise mode
shapes where the loads act, and the step means.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import bet_equations as eq
from .sampled import GAUSS_FRACTIONS
from .wing import WingModel, modal_force

CHORD_SAMPLES = 33     # points per strip at which phi is sampled along the chord
CHORD_DEGREE = 6       # degree of the chordwise polynomial fitted to those samples
REVERSAL = 1e-9        # |V_x| below this fraction of the strip's speed scale: stroke reversal


@dataclass(frozen=True)
class AeroCoefficients:
    """Fluid density and the empirical coefficients of Eqs. 20-21 (hawkmoth defaults, Table 1)."""

    rho: float = 1.2
    CLmax: float = 1.68
    CDmax: float = 3.06
    CD0: float = 0.07


@dataclass(frozen=True)
class BladeElements:
    """``n`` strips of equal width ``dr`` over the span, with the mode shapes along each chord.

    ``phi_coeffs[j, i, k]`` are the coefficients (highest power first) of a polynomial in the
    chordwise fraction ``s = (x - x_le)/c`` that gives ``phi_k`` along the chord of strip ``i``:
    the least-squares fit ``chord_fit`` (lowest power first) of the wing's own ``phi_k`` at the
    chord fractions ``chord_samples``.
    """

    r: np.ndarray
    dr: float
    c: np.ndarray
    x_le: np.ndarray
    x_te: np.ndarray
    x_mc: np.ndarray
    phi_coeffs: np.ndarray
    chord_samples: np.ndarray       # (CHORD_SAMPLES,)
    chord_fit: np.ndarray           # (CHORD_DEGREE + 1, CHORD_SAMPLES): samples -> coefficients

    @property
    def n_strips(self) -> int:
        return self.r.size

    @cached_property
    def _twist_and_mid(self):
        """Per strip: the chordwise slope of each mode (TE minus LE over the chord) and the modes
        at mid-chord; fixed by the wing, so worked out once."""
        le = self.modes_at(np.zeros(self.n_strips))
        te = self.modes_at(np.ones(self.n_strips))
        return (te - le) / self.c[:, None], self.modes_at(np.full(self.n_strips, 0.5))

    @cached_property
    def _shape_basis(self) -> np.ndarray:
        """``phi_coeffs`` as (n_strips, CHORD_DEGREE + 1, n_modes), lowest power first:
        ``phi = powers(s) @ basis`` strip by strip."""
        return np.ascontiguousarray(self.phi_coeffs[::-1].transpose(1, 0, 2))

    @cached_property
    def _basis_and_total(self) -> np.ndarray:
        """``phi_coeffs`` lowest power first, flattened to (powers x strips, n_modes), and a last
        column that sums the strips' zeroth powers (the total force)."""
        basis = np.ascontiguousarray(self.phi_coeffs[::-1]).reshape(-1, self.phi_coeffs.shape[2])
        total = np.zeros((basis.shape[0], 1))
        total[:self.n_strips] = 1.0
        return np.hstack([basis, total])

    @cached_property
    def _ones_and_r(self) -> np.ndarray:
        """(n_strips, 2): a column of ones and the strips' ``r`` (sums and first moments)."""
        return np.stack((np.ones(self.n_strips), self.r), axis=1)

    @cached_property
    def _constants(self) -> dict:
        return {}

    def constants(self, coef: AeroCoefficients) -> StripConstants:
        """The per-strip factors of Eqs. 19-25 for ``coef``, worked out once per coefficient set."""
        k = self._constants.get(coef)
        if k is None:
            half_q = eq.dynamic_pressure_force(coef.rho, self.c, self.dr, 1.0)
            am = eq.added_mass_factor(coef.rho, self.c, self.dr)
            n, r = self.n_strips, self.r
            # input row (Omega, dOmega, V_inf) -> V_x, V_z and the part of Eq. 25 linear in it:
            # the equations evaluated on each unit row (they are linear in it but for Omega_y Omega_z)
            rigid = np.zeros((9, 3, n))
            for j, unit in enumerate(np.eye(9)):
                rigid[j, 0], rigid[j, 1] = eq.strip_velocity(r, unit[0:3], unit[6:9])
                rigid[j, 2] = eq.added_mass_force(am, r, self.x_mc, (0.0, 0.0, 0.0), unit[3:6])
            a, b = eq.normal_force_factors(coef.CLmax, coef.CDmax, coef.CD0)
            k = StripConstants(half_q=half_q, sin1=half_q * a, sin3=half_q * b,
                               am=am, am_r=am * r, rigid=rigid, rigid_flat=rigid.reshape(9, 3 * n),
                               rigid_blocks=np.ascontiguousarray(rigid.transpose(1, 0, 2)))
            if len(self._constants) < 16:
                self._constants[coef] = k
        return k

    def elastic_motion(self, q, dq, ddq):
        """Two-way BET (docs/conventions.md): elastic twist ``theta`` (chordwise slope of W), normal
        velocity ``Wd`` and acceleration ``Wdd`` at mid-chord, per strip."""
        slope, mid = self._twist_and_mid
        return (slope @ np.asarray(q, dtype=float), mid @ np.asarray(dq, dtype=float),
                mid @ np.asarray(ddq, dtype=float))

    def added_mass_matrix(self, coef: AeroCoefficients, loads: StripLoads) -> np.ndarray:
        """``M_a[k, j]``: modal force k of the elastic added mass per unit ``ddq_j``, i.e. the
        two-way ``Q = Q(ddq = 0) - M_a @ ddq`` (with the loads' points of application)."""
        mid = self._twist_and_mid[1]
        return modal_force((self.constants(coef).am[:, None] * mid).T, self.load_shapes(loads)).T

    def load_shapes(self, loads: StripLoads) -> np.ndarray:
        """``phi_k`` where each strip's load acts, (..., n_strips, n_modes): at its centre of
        pressure; at stroke reversal (docs/conventions.md) the mean of both sides of Eq. 26; at
        rest, mid-chord."""
        return self.shapes_of(load_powers(loads.s_cp, loads.s_front, loads.reversal, loads.at_rest))

    def shapes_of(self, S: np.ndarray) -> np.ndarray:
        """``phi_k`` from the chordwise powers ``S`` (..., n_strips, CHORD_DEGREE + 1) of ``powers``."""
        return (S[..., None, :] @ self._shape_basis)[..., 0, :]

    def modes_at(self, s: np.ndarray) -> np.ndarray:
        """``phi_k(x_le + s*c, r)`` for each strip, ``s`` of shape (..., n_strips) -> (..., n_strips, n_modes)."""
        return self.shapes_of(powers(np.asarray(s, dtype=float)))

    def chordwise_point_loads(self, loads: StripLoads):
        """The strips' loads as the BET applies them to the modes, as point loads on the wing's
        own mode shapes: ``(x, y, F)``, x and y (n_strips, CHORD_SAMPLES), F (..., n_strips,
        CHORD_SAMPLES). ``phi_k`` where a strip's load acts is its chordwise polynomial, a
        weighted sum of ``phi_k`` at the chord samples, so the load ``dF`` at that point is the
        loads ``dF w_j`` at the samples: Eq. 16 of them with the wing's interpolation
        (``WingModel.modal_forces_at``) is the BET's ``Q``. The weights sum to 1 and their first
        moment is the load point's chord fraction: the same resultant and centre of pressure."""
        S = load_powers(loads.s_cp, loads.s_front, loads.reversal, loads.at_rest)
        dF = loads.dF_N + loads.dF_AM
        x = self.x_le[:, None] + self.chord_samples[None, :] * self.c[:, None]
        return x, np.broadcast_to(self.r[:, None], x.shape), dF[..., None] * (S @ self.chord_fit)


@dataclass(frozen=True)
class StripConstants:
    """Per strip: ``half_q = rho dr c / 2`` (Eq. 19 per unit |V|^2); ``dF_N = |V|^2 (sin1 sin A +
    sin3 sin^3 A)`` (Eqs. 20, 21 and 24 combined); the added-mass factor ``am = pi/4 rho c^2 dr``
    of Eq. 25 and ``am r``; ``rigid[j, b, i]``: what input ``j`` of a row (Omega, dOmega, V_inf)
    adds to strip i's ``V_x`` (b = 0), ``V_z`` (1) and the linear part of Eq. 25 (2)."""

    half_q: np.ndarray
    sin1: np.ndarray
    sin3: np.ndarray
    am: np.ndarray
    am_r: np.ndarray
    rigid: np.ndarray
    rigid_flat: np.ndarray
    rigid_blocks: np.ndarray        # (3, 9, n): each of V_x, V_z, Eq. 25 one contiguous product


def powers(s: np.ndarray) -> np.ndarray:
    """``s**j`` for j = 0..CHORD_DEGREE, in a new last axis (the chordwise polynomials' basis)."""
    return _powers_first(s).transpose(*range(1, s.ndim + 1), 0)


def _powers_first(s: np.ndarray) -> np.ndarray:
    """``powers`` with the power as the first axis (each power one contiguous product)."""
    S = np.empty((CHORD_DEGREE + 1,) + s.shape)
    S[0] = 1.0
    S[1] = s
    for j in range(2, CHORD_DEGREE + 1):
        np.multiply(S[j - 1], s, out=S[j])
    return S


def load_powers(s_cp, s_front, reversal, at_rest) -> np.ndarray:
    """``powers`` of the chord fraction where each strip's load acts (``load_shapes``); a mean
    of shapes is the shape of the mean of powers, the polynomials being linear in them."""
    return _load_powers_first(s_cp, s_front, reversal, at_rest).transpose(*range(1, s_cp.ndim + 1), 0)


def _load_powers_first(s_cp, s_front, reversal, at_rest) -> np.ndarray:
    S = _powers_first(s_cp)
    both = reversal & ~at_rest
    if both.any():
        S[:, both] = 0.5 * (_powers_first(s_front[both]) + _powers_first(1.0 - s_front[both]))
    return S


def blade_elements(wing: WingModel, n_strips: int = 20) -> BladeElements:
    """Cut ``wing`` into ``n_strips`` strips of equal width and tabulate its modes along each chord."""
    if int(n_strips) != n_strips or n_strips < 1:
        raise ValueError(f"n_strips must be a positive integer, got {n_strips!r}")
    n_strips = int(n_strips)
    dr = wing.span / n_strips
    r = wing.y_root + dr * (np.arange(n_strips) + 0.5)
    x_le, x_te = wing.x_le(r), wing.x_te(r)
    c = x_te - x_le
    # Chebyshev-Lobatto points in s keep the polynomial fit well conditioned up to the edges.
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, CHORD_SAMPLES))
    xs = x_le[:, None] + s[None, :] * c[:, None]
    phi = wing.modes_at(xs.ravel(), np.repeat(r, s.size)).reshape(n_strips, s.size, wing.n_modes)
    fit = np.linalg.pinv(np.vander(s, CHORD_DEGREE + 1))      # least squares, highest power first
    coeffs = (fit @ phi.transpose(1, 0, 2).reshape(s.size, -1)).reshape(CHORD_DEGREE + 1, n_strips, wing.n_modes)
    return BladeElements(r=r, dr=dr, c=c, x_le=x_le, x_te=x_te, x_mc=0.5 * (x_le + x_te),
                         phi_coeffs=coeffs, chord_samples=s, chord_fit=np.ascontiguousarray(fit[::-1]))


@dataclass(frozen=True)
class StripLoads:
    """Per-strip aerodynamic quantities of one instant, each of shape (n_strips,)."""

    A: np.ndarray       # angle of attack, Eq. 22 (atan2)
    V2: np.ndarray      # |V|^2
    dL: np.ndarray      # lift, Eq. 19 with Eq. 20
    dD: np.ndarray      # drag, Eq. 19 with Eq. 21
    dF_N: np.ndarray    # normal force, Eq. 24
    dF_A: np.ndarray    # axial force, Eq. 23
    dF_AM: np.ndarray   # added-mass normal force, Eq. 25
    s_cp: np.ndarray    # centre of pressure as a chord fraction from the leading edge, Eq. 26
    x_cp: np.ndarray    # centre of pressure, Eq. 26 (mid-chord at stroke reversal and at rest)
    s_front: np.ndarray     # Ahat/4: the chord fraction of Eq. 26 from the edge the air meets first
    reversal: np.ndarray    # V_x zero to round-off: both sides of Eq. 26 count, half each
    at_rest: np.ndarray     # |V| zero to round-off: only added mass acts, at mid-chord


def speed_scale(r, Omega, V_inf=None):
    """A strip's speed scale ``V_ref = r |Omega| + |V_inf|`` (docs/conventions.md, stroke reversal);
    the components may be arrays that broadcast with ``r``."""
    Ox, Oy, Oz = Omega
    V_ref = r * np.sqrt(Ox * Ox + Oy * Oy + Oz * Oz)
    if V_inf is not None:
        V_ref = V_ref + np.sqrt(V_inf[0] ** 2 + V_inf[1] ** 2 + V_inf[2] ** 2)
    return V_ref


def strip_loads(el: BladeElements, coef: AeroCoefficients, Omega, dOmega, elastic=None, V_inf=None,
                quadrant=None) -> StripLoads:
    """Eqs. 19-26 for every strip with angular velocity ``Omega``, ``dOmega``: of the rigid wing
    (one-way), or with ``elastic = (theta, Wd, Wdd)`` per strip from ``el.elastic_motion``
    (two-way BET of docs/conventions.md: twist, normal velocity and elastic added mass). In
    forward flight ``V_inf`` is the air's velocity relative to the hinge in the wing frame; its
    spanwise part is ignored (strip theory). ``quadrant``: see ``angle_quadrant``; each strip's
    Eq. 26 held on that quadrant's branch (equal to the plain one inside it)."""
    k = el.constants(coef)
    values = (*Omega, *dOmega, *(V_inf if V_inf is not None else (0.0, 0.0, 0.0)))
    if all(type(v) is float or type(v) is np.float64 for v in values):     # one instant: the common call
        rows = np.array(values, dtype=float)
    else:
        rows = np.stack(np.broadcast_arrays(*values), axis=-1).astype(float)
    per_strip = rows.ndim > 1 and rows.shape[-2] == el.n_strips and el.n_strips > 1
    if rows.ndim > 1 and not per_strip and rows.shape[-2] == 1:
        rows = rows[..., 0, :]                  # instants as a column against the strips
    Vx, Vz, dF_AM = _strip_motion(el, k, rows, elastic, per_strip)
    A, V2, sin_A, dF_N = _normal_force(k, Vx, Vz, elastic)
    s_front, s_cp = _centre(A, Vx, quadrant)
    reversal, at_rest = _reversal(el.r, Vx, V2, Omega, V_inf)
    if reversal.any():
        s_cp = np.where(reversal, 0.5, s_cp)
    return _loads(el, coef, k, A, V2, sin_A, dF_N, dF_AM, s_front, s_cp, reversal, at_rest)


def _loads(el, coef, k, A, V2, sin_A, dF_N, dF_AM, s_front, s_cp, reversal, at_rest) -> StripLoads:
    """The lift, drag and axial force of Eqs. 19-21 and 23 on top of the normal force and centre
    of pressure (shared by ``strip_loads`` and the step mean's latest instant)."""
    cos_A = np.cos(A)
    q = k.half_q * V2                                                           # Eq. 19
    dL = eq.lift_coefficient(coef.CLmax, sin_A, cos_A) * q
    dD = eq.drag_coefficient(coef.CD0, coef.CDmax, sin_A) * q
    dF_A = eq.axial_force(dL, dD, sin_A, cos_A)
    return StripLoads(A=A, V2=V2, dL=dL, dD=dD, dF_N=dF_N, dF_A=dF_A, dF_AM=dF_AM,
                      s_cp=s_cp, x_cp=el.x_le + s_cp * el.c, s_front=s_front, reversal=reversal, at_rest=at_rest)


# The pieces of Eqs. 19-26 that strip_loads and the step mean share; the components of Omega,
# dOmega and V_inf may be arrays of instants that broadcast against the strips.
def _strip_motion(el, k: StripConstants, rows, elastic, per_strip: bool = False):
    """``V_x``, ``V_z`` of the air relative to each strip (hover: ``r Omega_z``, ``-r Omega_x``;
    forward flight adds ``V_inf``'s x and z, strip theory ignoring its spanwise part; two-way
    subtracts the elastic normal velocity) and the added mass of Eq. 25 at mid-chord, from input
    rows ``(Omega, dOmega, V_inf)`` (..., 9), or (..., n_strips, 9) with ``per_strip``."""
    n = el.n_strips
    if per_strip:
        lin = np.einsum("...iw,wbi->...bi", rows, k.rigid)
        Vx, Vz, dF_AM = lin[..., 0, :], lin[..., 1, :], lin[..., 2, :]
        OyOz = rows[..., 1] * rows[..., 2]
    elif rows.ndim <= 2:
        # (3, instants, n): every later operation runs on contiguous blocks (about 25 % faster
        # than on the strided columns of one (instants, 3n) product at 20 strips)
        Vx, Vz, dF_AM = rows @ k.rigid_blocks
        OyOz = rows[..., 1:2] * rows[..., 2:3]
    else:
        lin = rows @ k.rigid_flat
        Vx, Vz, dF_AM = lin[..., :n], lin[..., n:2 * n], lin[..., 2 * n:]
        OyOz = rows[..., 1:2] * rows[..., 2:3]
    dF_AM = dF_AM - k.am_r * OyOz                   # Eq. 25's term not linear in the row: -am r Omega_y Omega_z
    if elastic is not None:
        Vz = Vz - elastic[1]
        dF_AM = dF_AM - k.am * elastic[2]
    return Vx, Vz, dF_AM


def _normal_force(k: StripConstants, Vx, Vz, elastic):
    """Angle of attack (Eq. 22), |V|^2, sin A and the normal force of Eqs. 19-21 and 24 in the
    combined form of ``eq.normal_force_factors`` (one polynomial in sin A)."""
    A = eq.angle_of_attack(Vx, Vz, None if elastic is None else elastic[0])
    V2 = Vx * Vx + Vz * Vz
    sin_A = np.sin(A)
    return A, V2, sin_A, V2 * sin_A * (k.sin1 + k.sin3 * (sin_A * sin_A))


def _centre(A, Vx, quadrant=None):
    """Eq. 26: ``Ahat/4`` from the edge the air meets first, and that as a fraction from the
    leading edge. ``Ahat = min(|A|, pi - |A|)`` is linear in ``A`` on each quadrant, with a kink
    between them; with ``quadrant`` each strip keeps its quadrant's line (continued beyond it)."""
    if quadrant is None:
        return eq.centre_of_pressure(A, Vx)
    centre = QUADRANT_CENTRES[quadrant]
    s_front = 0.25 * (_QUADRANT_SLOPE[quadrant] * (centre + _wrapped(A - centre)) + _QUADRANT_OFFSET[quadrant])
    return s_front, np.where(Vx >= 0.0, s_front, 1.0 - s_front)


# Quadrants of the angle of attack, counterclockwise: [-pi, -pi/2), [-pi/2, 0), [0, pi/2), [pi/2, pi);
# Ahat = slope A + offset on each.
QUADRANT_CENTRES = np.array([-0.75, -0.25, 0.25, 0.75]) * math.pi
_QUADRANT_SLOPE = np.array([1.0, -1.0, 1.0, -1.0])
_QUADRANT_OFFSET = np.array([math.pi, 0.0, 0.0, math.pi])


_wrapped = eq.wrapped


def angle_quadrant(A) -> np.ndarray:
    """Which quadrant of ``QUADRANT_CENTRES`` each angle of attack is in (0..3): between them
    Eq. 26's centre of pressure has a kink, which an ODE solver integrating the loads must not
    step across."""
    return np.clip(np.floor((np.asarray(A, dtype=float) + math.pi) / (0.5 * math.pi)), 0, 3).astype(int)


def quadrant_toward(A, quadrant) -> np.ndarray:
    """The quadrant next to ``quadrant`` on the side of its centre where ``A`` lies (where an angle
    that has just left ``quadrant`` went)."""
    side = np.sign(_wrapped(np.asarray(A, dtype=float) - QUADRANT_CENTRES[quadrant])).astype(int)
    return (quadrant + side) % 4


def quadrant_margin(A, quadrant) -> np.ndarray:
    """How far (rad) each angle is inside its ``quadrant``; negative once it has left it."""
    return 0.25 * math.pi - np.abs(_wrapped(np.asarray(A, dtype=float) - QUADRANT_CENTRES[quadrant]))


def _reversal(r, Vx, V2, Omega, V_inf):
    """Stroke reversal: where V_x is zero to round-off (against the strip's speed scale) the side
    of Eq. 26 would be picked by the sign of round-off in t; both halves count, or mid-chord where
    the strip is at rest relative to the air (docs/conventions.md)."""
    tol = REVERSAL * speed_scale(r, Omega, V_inf)
    return np.abs(Vx) <= tol, V2 <= tol * tol


def modal_forces(el: BladeElements, loads: StripLoads) -> tuple[np.ndarray, float | np.ndarray]:
    """Eq. 16 with point loads: ``Q_k = sum_i (dF_N + dF_AM)_i phi_k(x_cp_i, r_i)``; and total ``F_N``
    (loads of one instant: a float; of several, (instants, n_modes) and (instants,))."""
    dF = loads.dF_N + loads.dF_AM
    Q = modal_force(dF, el.load_shapes(loads))
    return (Q, float(dF.sum())) if dF.ndim == 1 else (Q, dF.sum(axis=-1))


def wing_loads(el: BladeElements, loads: StripLoads, Omega, V_inf=None, dq=None) -> tuple[np.ndarray, np.ndarray, float]:
    """The aerodynamic force ``F_w`` and moment ``M_w`` about the hinge in the wing frame, and the
    aerodynamic power ``P_aero`` (docs/conventions.md, physical results), of one instant's strips:
    strip force ``f_i = (dF_A, 0, dF_N + dF_AM)`` at its load point ``p_i = (x_cp, r, 0)``,
    ``M_w = sum p_i x f_i``, ``P_aero = -sum f_i . u_i`` with ``u_i = Omega x p_i - V_inf`` (plus
    the elastic normal velocity at ``p_i`` from the modal velocities ``dq``, two-way)."""
    fn = loads.dF_N + loads.dF_AM
    # Every sum is one of sum(fa), sum(fn), r.fa, r.fn, x.fn: one product for the first four.
    (sa, ra), (sn, rn) = (np.stack((loads.dF_A, fn)) @ el._ones_and_r).tolist()
    xn = float(loads.x_cp @ fn)
    Ox, Oy, Oz = (float(v) for v in Omega)
    # u = Omega x p - V_inf, its x and z (y carries no force): u_x = -Oz r - V_x, u_z = Ox r - Oy x - V_z
    power = -(-Oz * ra + Ox * rn - Oy * xn)
    if V_inf is not None:
        power += float(V_inf[0]) * sa + float(V_inf[2]) * sn
    if dq is not None:
        power -= float(fn @ (el.load_shapes(loads) @ np.asarray(dq, dtype=float)))
    return np.array([sa, 0.0, sn]), np.array([rn, -xn, -ra]), power


def spanwise_force_centre(r, dF_N) -> float | None:
    """The spanwise force centre (paper Fig. 8): ``r_F = sum r_i |dF_N,i| / sum |dF_N,i|`` over the
    strips at ``r`` (n,) and, for loads of several instants (instants, n), over the instants too
    (samples evenly spaced in time: the time-averaged centre). None where no strip carries a force."""
    w = np.abs(np.asarray(dF_N, dtype=float))
    total = float(w.sum())
    return float((w @ np.asarray(r, dtype=float)).sum()) / total if total > 0.0 else None


# Step means (docs/coupling.md): the BET's load averaged over a communication step.
def _root_in_step(f0, fm, f1, tol0, tol1):
    """Per strip, where the quadratic through ``f(0), f(1/2), f(1)`` changes sign inside the
    step; 1/2 where its ends share a sign, or where an end is zero to round-off (``tol``: the jump
    is at that end, and which side round-off puts it on must not matter)."""
    a, b = 2.0 * f0 - 4.0 * fm + 2.0 * f1, -3.0 * f0 + 4.0 * fm - f1
    crosses = (f0 * f1 < 0.0) & (np.abs(f0) > tol0) & (np.abs(f1) > tol1)
    tau = np.full(f0.shape, 0.5)
    if crosses.any():
        a, b, c = a[crosses], b[crosses], f0[crosses]
        disc = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
        qq = -0.5 * (b + np.copysign(disc, b))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1, r2 = qq / a, c / qq
        ok1 = np.isfinite(r1) & (r1 >= 0.0) & (r1 <= 1.0)
        root = np.where(ok1, r1, r2)
        linear = c / (c - f1[crosses])          # a quadratic that fails: the chord's root
        tau[crosses] = np.where(np.isfinite(root) & (root >= 0.0) & (root <= 1.0), root, linear)
    return tau


def step_mean_forces(el: BladeElements, coef: AeroCoefficients, inputs, two_way: bool = False, now: float | None = None,
                     instant: bool = False):
    """Mean over one communication step of Eq. 16's ``Q`` and of ``F_N``; with ``now`` (the
    fraction of the step the latest inputs belong to: 1 or 0) also ``Q`` and ``F_N`` at that
    instant, from the same vectorised evaluation: ``(Q_mean, F_N_mean[, Q, F_N])``; with
    ``instant`` too, a last item ``loads_now()`` that returns that instant's ``StripLoads`` (for
    the forces, moment and power of ``wing_loads``; worked out only when called).

    ``inputs(fractions)``: the FMU's inputs ``(Omega, dOmega, V_inf[, q, dq, ddq])`` as rows at
    those fractions of the step (the polynomial through its samples, exact at them). A strip whose
    ``V_x`` changes sign inside the step (its centre of pressure jumps from one edge to the other)
    is integrated on each side of the change separately, two Gauss points each; any other strip
    over the two halves of the step. The mean is then exact to O(h^4) on smooth loads and to
    the accuracy of the located change across a jump, where a sample is O(1) wrong."""
    n, r = el.n_strips, el.r
    k = el.constants(coef)
    last = 1.0 if now is None else now
    # The step's ends and middle, and the five instants every strip uses when none changes
    # sides: one evaluation of the input polynomial, one product for the strips' motion.
    rows = inputs(_EIGHT[last] if last in _EIGHT else np.r_[_ENDS, _HALVES, last])
    Vx, Vz, dF_AM = _strip_motion(el, k, rows[:, :9], None)
    if _least(Vx[0] * Vx[2]) < 0.0:
        # Some strip may change sides: split its step at the change (instants per strip).
        ends = rows[:3]
        column = [ends[:, [j]] for j in range(9)]
        tol = REVERSAL * speed_scale(r[None, :], column[0:3], column[6:9])
        tau = _root_in_step(Vx[0], Vx[1], Vx[2], tol[0], tol[2])
        fractions = np.empty((5, n))
        fractions[0], fractions[1] = GAUSS_FRACTIONS[0] * tau, GAUSS_FRACTIONS[1] * tau
        fractions[2] = tau + GAUSS_FRACTIONS[0] * (1.0 - tau)
        fractions[3] = tau + GAUSS_FRACTIONS[1] * (1.0 - tau)
        fractions[4] = last
        rows = inputs(fractions.ravel()).reshape(5, n, -1)
        weights = np.zeros((2, 5, n))                              # the mean's, the last instant's
        weights[0, 0] = weights[0, 1] = 0.5 * tau
        weights[0, 2] = weights[0, 3] = 0.5 - 0.5 * tau
        weights[1, 4] = 1.0
        Vx, Vz, dF_AM = _strip_motion(el, k, rows[..., :9], None, per_strip=True)
    else:
        weights = _QUARTERS_AND_LAST
        rows, Vx, Vz, dF_AM = rows[3:], Vx[3:], Vz[3:], dF_AM[3:]
    elastic, Vz, dF_AM = _elastic_rows(el, k, rows, Vz, dF_AM) if two_way else (None, Vz, dF_AM)
    A, V2, sin_A, dF_N = _normal_force(k, Vx, Vz, elastic)
    dF = dF_N + dF_AM
    s_front, s_cp = _centre(A, Vx)
    reversal = None
    # A strip at stroke reversal needs |V_x| within REVERSAL of its speed scale, below
    # REVERSAL (3 r_max + 3) max|input| at most: only then are the masks worked out.
    bound = _greatest(np.abs(rows[..., 0:9])) * (3.0 * r[-1] + 3.0)
    if _least(np.abs(Vx)) <= REVERSAL * bound:
        if rows.ndim == 3:
            Omega, V_inf = [rows[..., j] for j in range(3)], [rows[..., j] for j in range(6, 9)]
        else:
            Omega, V_inf = [rows[:, j:j + 1] for j in range(3)], [rows[:, j:j + 1] for j in range(6, 9)]
        reversal, at_rest = _reversal(r, Vx, V2, Omega, V_inf)
        s_cp = np.where(reversal, 0.5, s_cp)
        S = _load_powers_first(s_cp, s_front, reversal, at_rest)
    else:
        S = _powers_first(s_cp)                                     # (degree + 1, 5, n)
    # Q_k = sum over instants p and strips i of weight * dF * sum_j s^j basis[i, j, k]: the
    # weighted powers summed over the instants first (the mean, and the last instant alone),
    # then Eq. 16 with each (power, strip) as a load point whose "mode shape" is the basis
    # (its last column: 1 for s^0, which gives F_N).
    per_strip = np.add.reduce((weights * dF)[:, None] * S, axis=2)   # (2, degree + 1, n)
    out = modal_force(per_strip.reshape(2, -1), el._basis_and_total)
    Q_mean, Q = out[0, :-1], out[1, :-1]
    F_N_mean, F_N = out[:, -1].tolist()
    if now is None:
        return Q_mean, F_N_mean
    if not instant:
        return Q_mean, F_N_mean, Q, F_N

    def loads_now() -> StripLoads:         # the last of the five instants is ``now``
        masks = (reversal[-1], at_rest[-1]) if reversal is not None else (np.zeros(n, bool),) * 2
        return _loads(el, coef, k, A[-1], V2[-1], sin_A[-1], dF_N[-1], dF_AM[-1], s_front[-1], s_cp[-1], *masks)
    return Q_mean, F_N_mean, Q, F_N, loads_now


def _elastic_rows(el: BladeElements, k: StripConstants, rows, Vz, dF_AM):
    """Two-way: the elastic motion per strip from the rows' ``q, dq, ddq`` (``elastic_motion``
    at every instant), with ``V_z`` and the added mass it changes."""
    m = el.phi_coeffs.shape[2]
    slope, mid = el._twist_and_mid
    q, dq, ddq = (rows[..., 9 + i * m:9 + (i + 1) * m] for i in range(3))
    elastic = (_per_strip(q, slope), _per_strip(dq, mid), _per_strip(ddq, mid))
    return elastic, Vz - elastic[1], dF_AM - k.am * elastic[2]


def _per_strip(modal, shapes):
    """``sum_k modal[..., k] shapes[i, k]`` per strip i: (instants[, n], modes) -> (instants, n)."""
    if modal.ndim == 2:
        return modal @ shapes.T
    return np.einsum("pik,ik->pi", modal, shapes)


def _least(x) -> float:
    return float(np.minimum.reduce(x, axis=None))      # ndarray.min() adds a Python-level wrapper


def _greatest(x) -> float:
    return float(np.maximum.reduce(x, axis=None))


_ENDS = np.array([0.0, 0.5, 1.0])
_HALVES = np.array([0.5 * GAUSS_FRACTIONS[0], 0.5 * GAUSS_FRACTIONS[1],
                    0.5 + 0.5 * GAUSS_FRACTIONS[0], 0.5 + 0.5 * GAUSS_FRACTIONS[1]])
_EIGHT = {last: np.r_[_ENDS, _HALVES, last] for last in (0.0, 1.0)}
_QUARTERS_AND_LAST = np.array([[0.25, 0.25, 0.25, 0.25, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])[:, :, None]
