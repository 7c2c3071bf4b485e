"""The one-way FSI equations solved directly: kinematics, BET and Eq. 18 in one adaptive ODE solve.

No FMI and no communication step: the reference that co-simulated responses are checked against.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .bet import AeroCoefficients, blade_elements, modal_forces, strip_loads
from .kinematics import HarmonicKinematics
from .modal import ModalParameters, inertial_forces, modal_acceleration
from .wing import WingModel


def solve_one_way(wing: WingModel, kinematics: HarmonicKinematics, coef: AeroCoefficients,
                  t_eval: np.ndarray, n_strips: int = 20, zeta=None, f_n=None, q0=None, dq0=None,
                  rtol: float = 1e-10, atol: float = 1e-14) -> dict[str, np.ndarray]:
    """Everything a one-way run records, at ``t_eval``: kinematics, ``Q``, ``F_N``, ``q``, ``dq``,
    ``ddq`` and ``Q_inertial``. DOP853 with tight tolerances; the modes start from q0, dq0."""
    params = ModalParameters.from_wing(wing, f_n=f_n, zeta=zeta)
    elements = blade_elements(wing, n_strips)
    n = params.n_modes

    def forces(t):
        _, Omega, dOmega = kinematics.state(t)
        Q, F_N = modal_forces(elements, strip_loads(elements, coef, Omega, dOmega))
        return Omega, dOmega, Q, F_N

    def rhs(t, x):
        Omega, dOmega, Q, _ = forces(t)
        return np.concatenate([x[n:], modal_acceleration(params, x[:n], x[n:], Omega, dOmega, Q)])

    x0 = np.concatenate([np.zeros(n) if q0 is None else np.asarray(q0, float),
                         np.zeros(n) if dq0 is None else np.asarray(dq0, float)])
    sol = solve_ivp(rhs, (float(t_eval[0]), float(t_eval[-1])), x0, method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"monolithic solve failed: {sol.message}")
    q, dq = sol.y[:n].T, sol.y[n:].T
    out = {"time": sol.t, "q": q, "dq": dq, "Q": [], "F_N": [], "Q_inertial": [], "ddq": [],
           "angles": [], "Omega": [], "dOmega": []}
    for t, qi, dqi in zip(sol.t, q, dq):
        Omega, dOmega, Q, F_N = forces(t)
        out["Q"].append(Q)
        out["F_N"].append(F_N)
        out["Q_inertial"].append(inertial_forces(params, Omega, dOmega))
        out["ddq"].append(modal_acceleration(params, qi, dqi, Omega, dOmega, Q))
        out["angles"].append(kinematics.state(t)[0])
        out["Omega"].append(Omega)
        out["dOmega"].append(dOmega)
    return {k: np.asarray(v) for k, v in out.items()}
