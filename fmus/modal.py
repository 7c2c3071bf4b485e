"""The modal equation of motion (Eq. 18 with modal damping) and its co-simulation integrator.

    q_k'' + 2 zeta_k w_k q_k' + (w_k^2 - Omega_x^2 - Omega_y^2) q_k
        = dOmega . b_k - Omega_z (Omega . a_k) + Q_k

The integrator only sees its inputs (``Omega``, ``dOmega``, ``Q``) at communication points, since
FMI 2 gives no input derivatives here. It keeps the last few samples and integrates each step
with classical RK4 against the Lagrange polynomial through them (quadratic by default), so the
coupling error falls as h^3 rather than the h of held inputs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .wing import WingModel

N_KINEMATIC_INPUTS = 6   # Omega[1..3], dOmega[1..3] lead the input vector; Q[1..n] follow


@dataclass(frozen=True)
class ModalParameters:
    """Natural circular frequencies ``omega`` [rad/s], damping ratios ``zeta`` and Eqs. 10-11."""

    omega: np.ndarray
    zeta: np.ndarray
    a: np.ndarray   # (n_modes, 3)
    b: np.ndarray   # (n_modes, 3)

    @classmethod
    def from_wing(cls, wing: WingModel, f_n=None, zeta=None) -> "ModalParameters":
        f_n = wing.f_n if f_n is None else np.asarray(f_n, dtype=float)
        zeta = wing.zeta if zeta is None else np.asarray(zeta, dtype=float)
        return cls(omega=2 * math.pi * np.asarray(f_n, dtype=float),
                   zeta=np.asarray(zeta, dtype=float), a=wing.a, b=wing.b)

    @property
    def n_modes(self) -> int:
        return self.omega.size


def inertial_forces(p: ModalParameters, Omega, dOmega) -> np.ndarray:
    """Inertial-elastic modal forces of Eq. 18: Euler ``dOmega.b_k`` and centrifugal ``-Omega_z Omega.a_k``."""
    Omega = np.asarray(Omega, dtype=float)
    return p.b @ np.asarray(dOmega, dtype=float) - Omega[2] * (p.a @ Omega)


def modal_acceleration(p: ModalParameters, q, dq, Omega, dOmega, Q) -> np.ndarray:
    """``q''`` from Eq. 18 with modal damping."""
    stiffness = p.omega ** 2 - (Omega[0] ** 2 + Omega[1] ** 2)
    return (inertial_forces(p, Omega, dOmega) + np.asarray(Q, dtype=float)
            - 2.0 * p.zeta * p.omega * np.asarray(dq) - stiffness * np.asarray(q))


def lagrange_weights(nodes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``W[i, j]`` = j-th Lagrange basis polynomial on ``nodes`` evaluated at ``points[i]``."""
    W = np.ones((points.size, nodes.size))
    for j, tj in enumerate(nodes):
        for m, tm in enumerate(nodes):
            if m != j:
                W[:, j] *= (points - tm) / (tj - tm)
    return W


class ModalIntegrator:
    """Eq. 18 advanced over communication steps from sampled inputs.

    Inputs ``u = (Omega[3], dOmega[3], Q[n])`` are given once per step. ``inputs_at_step_end``
    says which instant they belong to: the start of the step (FMI semantics, a Jacobi master) or
    its end (a Gauss-Seidel master that has already advanced the upstream FMUs).
    """

    def __init__(self, params: ModalParameters, q0=None, dq0=None, input_order: int = 2,
                 substeps: int = 1, inputs_at_step_end: bool = False):
        n = params.n_modes
        self.params = params
        self.input_order = int(input_order)
        self.substeps = int(substeps)
        self.inputs_at_step_end = bool(inputs_at_step_end)
        self.t = 0.0
        self.q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.dq = np.zeros(n) if dq0 is None else np.array(dq0, dtype=float)
        self.sample_t = np.zeros(0)
        self.sample_u = np.zeros((0, N_KINEMATIC_INPUTS + n))
        self.ddq = np.zeros(n)
        self.Q_inertial = np.zeros(n)

    # --- state, for FMU state save/restore -----------------------------------------------
    def get_state(self) -> dict:
        return {"t": self.t, "q": self.q.copy(), "dq": self.dq.copy(), "ddq": self.ddq.copy(),
                "Q_inertial": self.Q_inertial.copy(), "sample_t": self.sample_t.copy(),
                "sample_u": self.sample_u.copy()}

    def set_state(self, state: dict) -> None:
        self.t = float(state["t"])
        for k in ("q", "dq", "ddq", "Q_inertial", "sample_t", "sample_u"):
            setattr(self, k, np.array(state[k], dtype=float))

    # --- stepping ------------------------------------------------------------------------
    def _add_sample(self, t: float, u) -> None:
        u = np.asarray(u, dtype=float)
        keep = self.input_order + 1
        if self.sample_t.size and abs(self.sample_t[-1] - t) <= 1e-12 * max(1.0, abs(t)):
            self.sample_u = self.sample_u.copy()
            self.sample_u[-1] = u
            return
        self.sample_t = np.append(self.sample_t, t)[-keep:]
        self.sample_u = np.vstack([self.sample_u, u])[-keep:]

    def _forcing(self, times: np.ndarray):
        """Stiffness ``w^2 - Omega_x^2 - Omega_y^2``, inertial force and total force at ``times``."""
        U = lagrange_weights(self.sample_t, times) @ self.sample_u
        Om, dOm, Q = U[:, 0:3], U[:, 3:6], U[:, 6:]
        p = self.params
        inertial = dOm @ p.b.T - Om[:, 2:3] * (Om @ p.a.T)
        stiffness = p.omega ** 2 - (Om[:, 0:1] ** 2 + Om[:, 1:2] ** 2)
        return stiffness, inertial, inertial + Q

    def _update_outputs(self) -> None:
        stiffness, inertial, force = self._forcing(np.array([self.t]))
        p = self.params
        self.Q_inertial = inertial[0]
        self.ddq = force[0] - 2.0 * p.zeta * p.omega * self.dq - stiffness[0] * self.q

    def start(self, t0: float, u0) -> None:
        """Initial inputs at ``t0``; outputs become valid."""
        self.t = float(t0)
        self.sample_t = np.zeros(0)
        self.sample_u = np.zeros((0, self.sample_u.shape[1]))
        self._add_sample(self.t, u0)
        self._update_outputs()

    def step(self, t: float, h: float, u) -> None:
        """Advance from ``t`` to ``t + h`` with the inputs ``u`` of this step."""
        self._add_sample(t + h if self.inputs_at_step_end else t, u)
        m = self.substeps
        hs = h / m
        times = t + hs * np.arange(0, 2 * m + 1) / 2.0    # substep starts, midpoints and ends
        stiffness, _, force = self._forcing(times)
        c = 2.0 * self.params.zeta * self.params.omega
        q, dq = self.q, self.dq

        def acc(i, qi, dqi):
            return force[i] - c * dqi - stiffness[i] * qi

        for j in range(m):
            i0, im, i1 = 2 * j, 2 * j + 1, 2 * j + 2
            k1q, k1v = dq, acc(i0, q, dq)
            k2q = dq + 0.5 * hs * k1v
            k2v = acc(im, q + 0.5 * hs * k1q, k2q)
            k3q = dq + 0.5 * hs * k2v
            k3v = acc(im, q + 0.5 * hs * k2q, k3q)
            k4q = dq + hs * k3v
            k4v = acc(i1, q + hs * k3q, k4q)
            q = q + hs / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + hs / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self.q, self.dq, self.t = q, dq, t + h
        self._update_outputs()
