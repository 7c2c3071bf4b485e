"""The one-way FSI equations solved directly: kinematics, BET and Eq. 18 in one adaptive ODE solve.

No FMI and no communication step: the reference that co-simulated responses are checked against.
What it keeps independent on purpose is everything co-simulation adds to the physics: no FMUs,
no sampled inputs or step means, no coupling scheme, and its own integrator (DOP853 at tight
tolerances instead of the structure's RK4 on interpolated samples); the two-way added mass is
solved for exactly instead of iterated. The physics itself — the BET's strips and Eq. 16
(fmus.bet), Eq. 18's stiffness and inertial forcing (fmus.modal), the kinematics and V_inf
(fmus.kinematics) — is the FMUs' own code, each formula written once; those functions are
checked on their own against closed forms and strips by hand (tests/test_bet.py and others).
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from flapfsi.fmus.bet import AeroCoefficients, blade_elements, modal_forces, strip_loads
from flapfsi.fmus.kinematics import air_velocity
from flapfsi.fmus.modal import ModalParameters, inertial_forces, modal_acceleration
from flapfsi.fmus.wing import WingModel


def solve_one_way(wing: WingModel, kinematics, coef: AeroCoefficients,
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
    elements = blade_elements(wing, n_strips)
    n = params.n_modes

    U = None if U is None or not np.any(U) else np.asarray(U, dtype=float)

    def evaluate(t, q, dq):
        """Omega, dOmega, ddq, and the Q and F_N that go with that ddq."""
        angles, Omega, dOmega = kinematics.state(t)
        V_inf = None if U is None else air_velocity(angles, U)
        if not two_way:
            Q, F_N = modal_forces(elements, strip_loads(elements, coef, Omega, dOmega, None, V_inf))
            return Omega, dOmega, modal_acceleration(params, q, dq, Omega, dOmega, Q), Q, F_N
        loads = strip_loads(elements, coef, Omega, dOmega, elements.elastic_motion(q, dq, np.zeros(n)), V_inf)
        Q0, _ = modal_forces(elements, loads)
        Ma = elements.added_mass_matrix(coef, loads)
        ddq = np.linalg.solve(np.eye(n) + Ma, modal_acceleration(params, q, dq, Omega, dOmega, Q0))
        loads = strip_loads(elements, coef, Omega, dOmega, elements.elastic_motion(q, dq, ddq), V_inf)
        Q, F_N = modal_forces(elements, loads)
        return Omega, dOmega, ddq, Q, F_N

    def rhs(t, x):
        return np.concatenate([x[n:], evaluate(t, x[:n], x[n:])[2]])

    x0 = np.concatenate([np.zeros(n) if q0 is None else np.asarray(q0, float),
                         np.zeros(n) if dq0 is None else np.asarray(dq0, float)])
    sol = solve_ivp(rhs, (float(t_eval[0]), float(t_eval[-1])), x0, method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"monolithic solve failed: {sol.message}")
    q, dq = sol.y[:n].T, sol.y[n:].T
    out = {"time": sol.t, "q": q, "dq": dq, "Q": [], "F_N": [], "Q_inertial": [], "ddq": [],
           "angles": [], "Omega": [], "dOmega": [], "V_inf": []}
    for t, qi, dqi in zip(sol.t, q, dq):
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


def solve_model(m, t_eval: np.ndarray, q0=None, dq0=None) -> dict[str, np.ndarray]:
    """``solve_one_way`` of a ``OneWayModel`` (flapfsi.studies.model), from its own initial state
    unless ``q0``, ``dq0`` are given."""
    return solve_one_way(m.wing, m.kinematics, m.coef, t_eval, m.n_strips, zeta=m.zeta, f_n=m.f_n,
                         q0=m.q0 if q0 is None else q0, dq0=m.dq0 if dq0 is None else dq0,
                         two_way=m.two_way, U=m.U)
