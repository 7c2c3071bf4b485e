"""The one-way hover physics solved directly, as fast as plain numpy allows: the limit the
co-simulation is measured against (benchmarks/limit.py).

One-way, the BET loads depend on the kinematics alone, so they are evaluated once for every
instant the integrator needs, vectorised over instants and strips (the same aerodynamic model the FMU
runs); Eq. 18 is then advanced at the communication step by the two-stage Gauss-Legendre
Runge-Kutta method (order 4), its stage instants being the Gauss points of each step. Why not
classical RK4: its stages sit on step ends and midpoints, and at 100 steps per wingbeat those fall
on hover's instants of rest, t = T/4, 3T/4, where a sample takes the at-rest rule of
docs/conventions.md rather than the limit (0.9 % in q_2; docs/accuracy.md). Each mode is a scalar
linear ODE, so a stage solve is a 4 x 4 linear system per mode and step. No FMI, no files.
"""
from __future__ import annotations

import numpy as np

from flapfsi.fmus.modal import ModalParameters, inertial_forces, modal_stiffness
from flapfsi.studies.model import SystemModel


def modal_loads(m: SystemModel, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(stiffness, force)`` of Eq. 18 at ``times``, each (len, modes): ``w^2 - Omega_x^2 -
    Omega_y^2`` and the inertial-elastic plus aerodynamic modal force (hover: no air speed)."""
    if m.two_way or (m.U is not None and np.any(m.U)):
        raise ValueError("the direct solution is the one-way hover: no two-way BET, no forward flight")
    p = ModalParameters.from_wing(m.wing, f_n=m.f_n, zeta=m.zeta)
    _, Omega, dOmega = m.kinematics.state(times, xp=np)
    Om, dOm = np.array(Omega), np.array(dOmega)                        # (3, len)
    Q = m.aero.loads([o[:, None] for o in Om], [d[:, None] for d in dOm]).Q
    return modal_stiffness(p, Om), inertial_forces(p, Om, dOm).T + Q


GAUSS_C = np.array([0.5 - np.sqrt(3.0) / 6.0, 0.5 + np.sqrt(3.0) / 6.0])
GAUSS_A = np.array([[0.25, 0.25 - np.sqrt(3.0) / 6.0], [0.25 + np.sqrt(3.0) / 6.0, 0.25]])


def solve_direct(m: SystemModel, start: float, step: float, n_steps: int) -> dict[str, np.ndarray]:
    """``time`` and ``q``, ``dq`` (n_steps + 1, modes) at the step ends, from the model's q0, dq0.

    Per mode, ``y = (q, dq)``, ``y' = A(t) y + (0, f(t))`` with ``A = [[0, 1], [-g, -c]]``; the
    stage slopes ``K_i = A_i (y + h sum_j a_ij K_j) + b_i`` are solved exactly."""
    p = ModalParameters.from_wing(m.wing, f_n=m.f_n, zeta=m.zeta)
    n = p.n_modes
    times = (start + step * (np.arange(n_steps)[:, None] + GAUSS_C[None, :])).ravel()
    g, f = modal_loads(m, times)
    g, f = g.reshape(n_steps, 2, n), f.reshape(n_steps, 2, n)
    c, h = p.damping, step
    # The stage system M K = r for every step and mode at once; unknowns (Kq1, Kv1, Kq2, Kv2).
    M = np.zeros((n_steps, n, 4, 4))
    for i in range(2):
        for j in range(2):
            w = h * GAUSS_A[i, j]
            # Kq_i = v + h sum_j a_ij Kv_j ;  Kv_i = -g_i (q + h sum a_ij Kq_j) - c (v + h sum a_ij Kv_j) + f_i
            M[:, :, 2 * i, 2 * j + 1] -= w
            M[:, :, 2 * i + 1, 2 * j] += w * g[:, i, :]
            M[:, :, 2 * i + 1, 2 * j + 1] += w * c[None, :]
        M[:, :, 2 * i, 2 * i] += 1.0
        M[:, :, 2 * i + 1, 2 * i + 1] += 1.0
    # The right-hand side is linear in (q, v): r = R (q, v) + s, so K = M^-1 R y + M^-1 s.
    R = np.zeros((n_steps, n, 4, 2))
    s = np.zeros((n_steps, n, 4))
    for i in range(2):
        R[:, :, 2 * i, 1] = 1.0
        R[:, :, 2 * i + 1, 0] = -g[:, i, :]
        R[:, :, 2 * i + 1, 1] = -c[None, :]
        s[:, :, 2 * i + 1] = f[:, i, :]
    KR = np.linalg.solve(M, R)                     # (steps, modes, 4, 2)
    Ks = np.linalg.solve(M, s[..., None])[..., 0]  # (steps, modes, 4)
    # y_{k+1} = y_k + h/2 (K_1 + K_2) = P_k y_k + u_k
    P = np.eye(2)[None, None] + 0.5 * h * (KR[:, :, 0:2, :] + KR[:, :, 2:4, :])
    u = 0.5 * h * (Ks[:, :, 0:2] + Ks[:, :, 2:4])
    y = np.empty((n_steps + 1, n, 2))
    y[0, :, 0], y[0, :, 1] = m.q0, m.dq0
    for k in range(n_steps):
        y[k + 1] = np.einsum("mij,mj->mi", P[k], y[k]) + u[k]
    return {"time": start + step * np.arange(n_steps + 1), "q": y[:, :, 0], "dq": y[:, :, 1]}
