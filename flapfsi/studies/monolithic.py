"""The one-way FSI equations solved directly: kinematics, BET and Eq. 18 in one adaptive ODE solve.

No FMI and no communication step: the reference that co-simulated responses are checked against.
What it keeps independent on purpose is everything co-simulation adds to the physics: no FMUs,
no sampled inputs or step means, no coupling scheme, and its own integrator (DOP853 at tight
tolerances instead of the structure's RK4 on interpolated samples, restarted at every instant
where the strip loads change branch: from the kinematics beforehand, and two-way, where the
elastic twist moves an angle of attack across a kink of Eq. 26, by events); the two-way added
mass is solved for exactly instead of iterated. The physics itself — the BET's strips and Eq. 16
(fmus.aero_models' BetModel), Eq. 18's stiffness and inertial forcing (fmus.modal), the kinematics and V_inf
(fmus.kinematics) — is the FMUs' own code, each formula written once; those functions are
checked on their own against closed forms and strips by hand (tests/test_bet.py and others).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from flapfsi.fmus.aero_models import AeroCoefficients, BetModel
from flapfsi.fmus.kinematics import TableKinematics, air_velocity
from flapfsi.fmus.modal import ModalParameters, inertial_forces, modal_acceleration
from flapfsi.fmus.wing import WingModel


def solve_one_way(wing: WingModel, kinematics, coef: AeroCoefficients | BetModel,
                  t_eval: np.ndarray, n_strips: int = 20, zeta=None, f_n=None, q0=None, dq0=None,
                  rtol: float = 1e-10, atol: float = 1e-14, two_way: bool = False, U=None) -> dict[str, np.ndarray]:
    """Everything a run records, at ``t_eval``: kinematics, ``Q``, ``F_N``, ``q``, ``dq``, ``ddq``
    and ``Q_inertial``. DOP853 with tight tolerances; the modes start from q0, dq0.

    ``kinematics``: any of flapfsi.fmus.kinematics' (``state(t)``); ``U``: the hinge's velocity
    in XYZ (forward flight), which the BET sees as ``V_inf = -R^T U``.

    ``two_way``: the BET sees the wing's elastic motion (docs/conventions.md). Its elastic added mass
    is linear in ``ddq``, ``Q = Q(ddq = 0) - M_a ddq``, so Eq. 18 is solved for ``ddq`` directly:
    ``(I + M_a) ddq = f(t, q, dq) + Q(ddq = 0) - c dq - g q``."""
    params = ModalParameters.from_wing(wing, f_n=f_n, zeta=zeta)
    model = coef if isinstance(coef, BetModel) else BetModel(wing, coef, n_strips)   # coefficients, or the model
    n = params.n_modes

    U = None if U is None or not np.any(U) else np.asarray(U, dtype=float)

    def evaluate(t, q, dq, quadrant=None, loads_too=True):
        """Omega, dOmega, ddq, and the Q and F_N that go with that ddq (two-way: each strip's
        centre of pressure held on ``quadrant``'s branch, if given; without ``loads_too``, which
        the ODE's right-hand side does not need, Q and F_N None)."""
        if not two_way:
            Omega, dOmega, _, loads = loads_at(model, kinematics, U, t)
            Q, F_N = model.modal_forces(loads)
            return Omega, dOmega, modal_acceleration(params, q, dq, Omega, dOmega, Q), Q, F_N
        Omega, dOmega, V_inf, loads = loads_at(model, kinematics, U, t,
                                               model.elastic_motion(q, dq, np.zeros(n)), quadrant)
        Q0, _ = model.modal_forces(loads)
        Ma = model.added_mass_matrix(loads)
        ddq = np.linalg.solve(np.eye(n) + Ma, modal_acceleration(params, q, dq, Omega, dOmega, Q0))
        if not loads_too:
            return Omega, dOmega, ddq, None, None
        loads = model.strip_loads(Omega, dOmega, model.elastic_motion(q, dq, ddq), V_inf, quadrant)
        Q, F_N = model.modal_forces(loads)
        return Omega, dOmega, ddq, Q, F_N

    def angles_of_attack(t, x):
        """Each strip's A (two-way: with its elastic twist and normal velocity; ddq plays no part)."""
        return loads_at(model, kinematics, U, t, model.elastic_motion(x[:n], x[n:], np.zeros(n)))[3].A

    t_eval = np.asarray(t_eval, dtype=float)
    t0, t1 = float(t_eval[0]), float(t_eval[-1])
    bounds = [t0, *branch_switches(model, kinematics, U, t0, t1, t_eval.size), t1] if t1 > t0 else []
    x = np.concatenate([np.zeros(n) if q0 is None else np.asarray(q0, float),
                        np.zeros(n) if dq0 is None else np.asarray(dq0, float)])
    q, dq = np.empty((t_eval.size, n)), np.empty((t_eval.size, n))
    q[0], dq[0] = x[:n], x[n:]
    for a, b in zip(bounds[:-1], bounds[1:]):
        # [a, b) is one branch and b the next one's first instant: the stage at b sees its left limit
        last = math.nextafter(b, -math.inf)
        idx = np.nonzero((t_eval > a) & (t_eval <= b))[0]
        grid = t_eval[idx] if idx.size and t_eval[idx[-1]] == b else np.append(t_eval[idx], b)

        def rhs(t, x, quadrant=None, last=last):
            return np.concatenate([x[n:], evaluate(min(t, last), x[:n], x[n:], quadrant, loads_too=False)[2]])

        if two_way:
            states = _held_quadrants(rhs, lambda t, x, last=last: angles_of_attack(min(t, last), x),
                                     a, b, x, grid, rtol, atol)
        else:
            states = _dop853(rhs, a, b, x, rtol, atol, t_eval=grid).y.T
        q[idx], dq[idx] = states[:idx.size, :n], states[:idx.size, n:]
        x = states[-1]
    out = {"time": t_eval, "q": q, "dq": dq, "Q": [], "F_N": [], "Q_inertial": [], "ddq": [],
           "angles": [], "Omega": [], "dOmega": [], "V_inf": []}
    for t, qi, dqi in zip(t_eval, q, dq):
        Omega, dOmega, ddq, Q, F_N = evaluate(t, qi, dqi)
        out["Q"].append(Q)
        out["F_N"].append(F_N)
        out["Q_inertial"].append(inertial_forces(params, Omega, dOmega))
        out["ddq"].append(ddq)
        out["angles"].append(kinematics.state(t)[0])
        out["V_inf"].append((0.0, 0.0, 0.0) if U is None else air_velocity(out["angles"][-1], U))
        out["Omega"].append(Omega)
        out["dOmega"].append(dOmega)
    return {k: np.asarray(v) for k, v in out.items()}


def loads_at(model: BetModel, kinematics, U, t: float, elastic=None, quadrant=None):
    """``(Omega, dOmega, V_inf, strip_loads)`` at ``t``: the kinematics, the air's velocity from the
    hinge's ``U`` (None: hover) and Eqs. 19-26 (``strip_loads``' ``elastic`` and ``quadrant``)."""
    angles, Omega, dOmega = kinematics.state(t)
    V_inf = None if U is None else air_velocity(angles, U)
    return Omega, dOmega, V_inf, model.strip_loads(Omega, dOmega, elastic, V_inf, quadrant)


def solve_model(m, t_eval: np.ndarray, q0=None, dq0=None) -> dict[str, np.ndarray]:
    """``solve_one_way`` of a ``SystemModel`` (flapfsi.system), from its own initial state
    unless ``q0``, ``dq0`` are given."""
    return solve_one_way(m.wing, m.kinematics, m.aero, t_eval, zeta=m.zeta, f_n=m.f_n,
                         q0=m.q0 if q0 is None else q0, dq0=m.dq0 if dq0 is None else dq0,
                         two_way=m.two_way, U=m.U)


# rad: a strip's quadrant counts this far beyond its edges. An event's instant is found to about
# 1e-15 s, where a fast-turning angle can still be short of the edge (3.5e-11 rad, a root strip
# just after stroke reversal): the strip moved on starts inside its new quadrant. It moves the
# centre of pressure by less than 1e-9 chords, for an instant (1e-11 and 1e-13 give the same states).
HYSTERESIS = 1e-9
STALLED = 5        # events in a row at one instant: an angle sits on a quadrant's edge, round-off picking its side
ON_THE_EDGE = 1e-6     # s: then the plain loads are integrated this long (the edge's kink inside a step)


def _held_quadrants(rhs, angles_of_attack, a: float, b: float, x, grid, rtol: float, atol: float) -> np.ndarray:
    """The states at ``grid`` (ending at b) of DOP853 from ``x`` at ``a``, with each strip's centre
    of pressure held on its angle of attack's quadrant (``rhs(t, x, quadrant)``) and the solve
    restarted where an angle leaves its quadrant: there Eq. 26 has a kink, and where it depends on
    the elastic twist (two-way) no list made beforehand can know the instant. An event locates
    it; the strip moves on to the quadrant it entered and the solve goes on from there."""
    quadrant = BetModel.angle_quadrant(angles_of_attack(a, x))
    memo = {}

    def margin(t, x):              # > 0 while every strip is inside its quadrant (or HYSTERESIS beyond)
        key = (t, x.tobytes())
        if key not in memo:
            memo.clear()
            memo[key] = float(BetModel.quadrant_margin(angles_of_attack(t, x), quadrant).min()) + HYSTERESIS
        return memo[key]
    margin.terminal, margin.direction = True, -1
    done, t0, stalled = [], a, 0
    while True:
        sol = _dop853(lambda t, x, quadrant=quadrant: rhs(t, x, quadrant), t0, b, x, rtol, atol,
                      t_eval=grid[len(done):], events=margin)
        done.extend(np.reshape(sol.y, (len(x), -1)).T)      # no grid point before the event: sol.y is []
        if sol.status == 0:
            return np.array(done)
        te, x = float(sol.t_events[0][0]), sol.y_events[0][0]
        stalled = stalled + 1 if te - t0 <= 1e-12 * abs(te) else 0     # no progress (round-off apart)
        t0 = te
        if stalled >= STALLED:        # e.g. from rest at a stroke reversal: no twist moves A off the edge
            t0, x = _plain_stretch(rhs, t0, min(t0 + ON_THE_EDGE, b), x, grid, done, rtol, atol)
            if t0 == b:
                return np.array(done)
            quadrant, stalled = BetModel.angle_quadrant(angles_of_attack(t0, x)), 0
            memo.clear()
            continue
        A = angles_of_attack(t0, x)
        inside = BetModel.quadrant_margin(A, quadrant)
        left = inside < 0.5 * HYSTERESIS                 # the strip that met the event, and any at the edge with it
        left[np.argmin(inside)] = True
        quadrant = np.where(left, BetModel.quadrant_toward(A, quadrant), quadrant)
        memo.clear()


def _dop853(fun, a: float, b: float, x, rtol: float, atol: float, **options):
    """``solve_ivp`` with DOP853 from ``a`` to ``b``; a failure raises, naming where it started."""
    sol = solve_ivp(fun, (a, b), x, method="DOP853", rtol=rtol, atol=atol, **options)
    if not sol.success:
        raise RuntimeError(f"monolithic solve failed at t = {a:.6g} s: {sol.message}")
    return sol


def _plain_stretch(rhs, a: float, b: float, x, grid, done: list, rtol: float, atol: float):
    """DOP853 on the plain loads from ``a`` to ``b``: the grid points in (a, b] join ``done``;
    returns ``(b, state at b)``."""
    sol = _dop853(lambda t, x: rhs(t, x, None), a, b, x, rtol, atol, dense_output=True)
    points = grid[len(done):]
    points = points[points <= b]
    done.extend(sol.sol(points).T if points.size else ())
    return b, sol.y[:, -1]


SAMPLES_PER_WINGBEAT = 400     # to find where a strip's V_x changes sign or comes close to zero
NEAR_ZERO = 1e-2               # a sampled local minimum of |cos A| this small may touch V_x = 0 between samples
CHUNK = 20_000                 # sampled instants per vectorised strip-load evaluation


def branch_of(loads) -> np.ndarray:
    """Per strip, which piece of Eq. 26 its centre of pressure is on: the side (leading edge,
    mid-chord band, trailing edge) and, off the band, the sign of V_z (sin A): Ahat has its kink
    at A = 0 and pi. (V_z can change sign inside the band only where all of V is as small as the
    band: there the loads are of the band's size squared and the kink is lost in round-off.)"""
    side = np.sign(loads.s_cp - 0.5)
    return 3 * side + np.where(side == 0, 0.0, np.sign(np.sin(loads.A)))


def branch_switches(model: BetModel, kinematics, U, t0: float, t1: float,
                    n_eval: int = 0) -> list[float]:
    """The instants in (t0, t1) where the strip loads change branch, each to the float: the first
    instant of the new branch. They depend on the kinematics alone: a strip's centre of pressure
    (Eq. 26) sits near the leading edge while the air meets it there (V_x > 0), near the trailing
    edge for V_x < 0, and at mid-chord inside the stroke-reversal band (docs/conventions.md), all
    of which the rigid strip loads' ``s_cp`` shows (V_x has no elastic part); off the band it has a
    kink where V_z changes sign (``branch_of``: A through 0 or pi; in hover with V_x, in forward
    flight at instants of its own, where DOP853 stepping across them was 2.8e-9 off). Where V_x touches
    zero without changing sign the band lasts about sqrt(REVERSAL) of the stroke's time scale (4e-7
    s at 25 Hz), long enough to matter and too short for an error estimate to find. A kinematics
    table's knots are switches too (its second derivatives have kinks there). Integrating from one
    switch to the next gives DOP853 a smooth right-hand side: 2-5 times fewer evaluations, and the
    mid-chord pulses integrated instead of stepped over."""
    def rigid(t):
        return loads_at(model, kinematics, U, t)[3]

    def sampled(ts):
        return _sampled_branches(model, kinematics, U, ts)

    f = float(getattr(kinematics, "f", 0.0))
    ts = np.linspace(t0, t1, max(101, 4 * n_eval, math.ceil(SAMPLES_PER_WINGBEAT * f * (t1 - t0)) + 1))
    sides, branches, near = sampled(ts)
    brackets = [(ts[:-1], branches[:-1], ts[1:], branches[1:])]
    # V_x down to zero and back between samples: find the closest approach, and the band around it
    touches = (near[1:-1] <= near[:-2]) & (near[1:-1] < near[2:]) & (near[1:-1] < NEAR_ZERO) & (sides[1:-1] != 0)
    for i in np.unique(np.nonzero(touches)[0]) + 1:
        inside = []
        for j in np.nonzero(touches[i - 1])[0]:
            if any(s[j] == 0 for s in inside):
                continue                            # found with another strip's band
            u = minimize_scalar(lambda u, t=ts[i], j=j: abs(math.cos(rigid(t + u).A[j])), method="bounded",
                                bounds=(ts[i - 1] - ts[i], ts[i + 1] - ts[i]), options={"xatol": 1e-15}).x
            at = rigid(ts[i] + u)
            if np.sign(at.s_cp[j] - 0.5) == 0:
                inside.append(np.sign(at.s_cp - 0.5))
                b = branch_of(at)[None, :]
                brackets += [(ts[i - 1:i], branches[i - 1:i], np.array([ts[i] + u]), b),
                             (np.array([ts[i] + u]), b, ts[i + 1:i + 2], branches[i + 1:i + 2])]
    found = _bisected(rigid, sampled, *(np.concatenate(a) for a in zip(*brackets)))
    if isinstance(kinematics, TableKinematics):
        knots = np.asarray(kinematics.spline.x[:-1], dtype=float) / kinematics.f
        period = 1.0 / kinematics.f
        for k in range(math.floor(t0 / period), math.ceil(t1 / period) + 1):
            found.extend((k * period + knots).tolist())
    return sorted({t for t in found if t0 < t < t1})


def _sampled_branches(model, kinematics, U, ts):
    """Each strip's side (-1 leading edge, 0 mid-chord band, 1 trailing), ``branch_of`` and
    |cos A| at the instants ``ts`` (rigid loads): one vectorised evaluation per CHUNK of them."""
    out = [], [], []
    for chunk in np.array_split(ts, max(1, math.ceil(ts.size / CHUNK))):
        angles, Omega, dOmega = kinematics.state(chunk, xp=np)

        def column(v, shape=chunk.shape):           # instants as a column against the strips
            return tuple(np.broadcast_to(np.asarray(x, dtype=float), shape)[:, None] for x in v)
        V_inf = None if U is None else column(np.array([air_velocity(a, U) for a in zip(*angles)]).T)
        loads = model.strip_loads(column(Omega), column(dOmega), None, V_inf)
        for o, v in zip(out, (np.sign(loads.s_cp - 0.5), branch_of(loads), np.abs(np.cos(loads.A)))):
            o.append(v)
    return tuple(np.concatenate(o) for o in out)


def _bisected(rigid, sampled, lo, branch_lo, hi, branch_hi) -> list[float]:
    """Every switch in the brackets (lo, hi], each strip switching at most once in one: all halved
    at once, each level one vectorised evaluation (``sampled``), down to adjacent floats. Each
    switch so found is checked with the loads of one instant (``rigid``: those the solve
    evaluates), and sought with those alone wherever they differ by round-off."""
    found = []

    def bisect_one(lo, branch_lo, hi, branch_hi):
        pending = [(lo, branch_lo, hi, branch_hi)]
        while pending:
            lo, branch_lo, hi, branch_hi = pending.pop()
            if np.array_equal(branch_lo, branch_hi):
                continue
            mid = 0.5 * (lo + hi)
            if mid <= lo or mid >= hi:              # adjacent floats
                found.append(hi)
                continue
            branch_mid = branch_of(rigid(mid))
            pending += [(lo, branch_lo, mid, branch_mid), (mid, branch_mid, hi, branch_hi)]

    origin = np.arange(lo.size)
    start_lo, start_hi, sought = lo, hi, set()
    while lo.size:
        changes = (branch_lo != branch_hi).any(axis=1)
        lo, branch_lo, hi, branch_hi, origin = (a[changes] for a in (lo, branch_lo, hi, branch_hi, origin))
        mid = 0.5 * (lo + hi)
        adjacent = (mid <= lo) | (mid >= hi)
        for i in np.nonzero(adjacent)[0]:
            if (np.array_equal(branch_of(rigid(lo[i])), branch_lo[i])
                    and np.array_equal(branch_of(rigid(hi[i])), branch_hi[i])):
                found.append(float(hi[i]))
            elif origin[i] not in sought:           # the whole starting bracket, once
                sought.add(origin[i])
                a, b = start_lo[origin[i]], start_hi[origin[i]]
                bisect_one(a, branch_of(rigid(a)), b, branch_of(rigid(b)))
        halve = ~adjacent
        lo, branch_lo, hi, branch_hi, origin, mid = (a[halve] for a in (lo, branch_lo, hi, branch_hi, origin, mid))
        if not mid.size:
            break
        branch_mid = sampled(mid)[1]
        lo, hi = np.concatenate([lo, mid]), np.concatenate([mid, hi])
        branch_lo, branch_hi = np.concatenate([branch_lo, branch_mid]), np.concatenate([branch_mid, branch_hi])
        origin = np.concatenate([origin, origin])
    return found
