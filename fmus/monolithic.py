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
                  t_eval: np.ndarray, n_strips: int = 20, zeta=None, f_n=None,
                  rtol: float = 1e-10, atol: float = 1e-14) -> dict[str, np.ndarray]:
    """Modal response ``q``, ``dq`` and the forces ``Q``, ``Q_inertial`` at ``t_eval``, from rest."""
    params = ModalParameters.from_wing(wing, f_n=f_n, zeta=zeta)
    elements = blade_elements(wing, n_strips)
    n = params.n_modes

    def forces(t):
        _, Omega, dOmega = kinematics.state(t)
        Q, _ = modal_forces(elements, strip_loads(elements, coef, Omega, dOmega))
        return Omega, dOmega, Q

    def rhs(t, x):
        Omega, dOmega, Q = forces(t)
        return np.concatenate([x[n:], modal_acceleration(params, x[:n], x[n:], Omega, dOmega, Q)])

    sol = solve_ivp(rhs, (float(t_eval[0]), float(t_eval[-1])), np.zeros(2 * n), method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"monolithic solve failed: {sol.message}")
    Q = np.array([forces(t)[2] for t in t_eval])
    Qi = np.array([inertial_forces(params, *forces(t)[:2]) for t in t_eval])
    return {"time": sol.t, "q": sol.y[:n].T, "dq": sol.y[n:].T, "Q": Q, "Q_inertial": Qi}
