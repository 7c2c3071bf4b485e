"""The modal equation of motion (Eq. 18 with modal damping) and its co-simulation integrator.

    q_k'' + 2 zeta_k w_k q_k' + (w_k^2 - Omega_x^2 - Omega_y^2) q_k
        = dOmega . b_k - Omega_z (Omega . a_k) + Q_k

The integrator only sees its inputs (``Omega``, ``dOmega``, ``Q``) at communication points, since
FMI 2 gives no input derivatives here. It keeps the last few samples and integrates each step
with classical RK4 against the Lagrange polynomial through them (quadratic by default), so the
coupling error falls as h^3 rather than the h of held inputs. ``Q`` may instead be the mean over
each step (an aerodynamic FMU's ``Q_mean``), read back by fmus.sampled.CellMeans: a load that
jumps inside a step then costs O(h^2), not O(h).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .sampled import CellMeans, SampleHistory
from .wing import WingModel

RK4_STEP_LIMIT = 1.0     # largest h_sub * rate of a substep (see ModalIntegrator.substeps_for)
MAX_SUBSTEPS = 1000
SAMPLES_PER_PERIOD = 10  # fewer communication samples per period of a mode: its inputs are too coarse


@dataclass(frozen=True)
class ModalParameters:
    """Natural circular frequencies ``omega`` [rad/s], damping ratios ``zeta`` and Eqs. 10-11."""

    omega: np.ndarray
    zeta: np.ndarray
    a: np.ndarray   # (n_modes, 3)
    b: np.ndarray   # (n_modes, 3)

    @classmethod
    def from_wing(cls, wing: WingModel, f_n=None, zeta=None) -> ModalParameters:
        f_n = wing.f_n if f_n is None else np.asarray(f_n, dtype=float)
        zeta = wing.zeta if zeta is None else np.asarray(zeta, dtype=float)
        return cls(omega=2 * math.pi * np.asarray(f_n, dtype=float),
                   zeta=np.asarray(zeta, dtype=float), a=wing.a, b=wing.b)

    @property
    def n_modes(self) -> int:
        return self.omega.size

    @cached_property
    def omega2(self) -> np.ndarray:
        return self.omega ** 2

    @cached_property
    def damping(self) -> np.ndarray:
        """Eq. 18's damping coefficient ``2 zeta_k w_k`` [1/s]."""
        return 2.0 * self.zeta * self.omega


def modal_stiffness(p: ModalParameters, Omega) -> np.ndarray:
    """Eq. 18's stiffness ``w_k^2 - Omega_x^2 - Omega_y^2`` (the elastic stiffness less the
    centrifugal softening): (n_modes,), or (instants, n_modes) when Omega's components are arrays."""
    Ox, Oy = Omega[0], Omega[1]
    softening = Ox * Ox + Oy * Oy
    if isinstance(softening, np.ndarray):          # instants: a column against the modes
        softening = softening[..., None]
    return p.omega2 - softening


def inertial_forces(p: ModalParameters, Omega, dOmega) -> np.ndarray:
    """Inertial-elastic modal forces of Eq. 18: Euler ``dOmega.b_k`` and centrifugal ``-Omega_z Omega.a_k``;
    (n_modes,), or (n_modes, instants) when the components are arrays (rows of ``Omega``)."""
    Omega = np.asarray(Omega, dtype=float)
    return p.b @ np.asarray(dOmega, dtype=float) - Omega[2] * (p.a @ Omega)


def modal_energies(p: ModalParameters, q, dq) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per instant (rows of q, dq): the elastic energy ``1/2 sum w_k^2 q_k^2``, the kinetic energy
    ``1/2 sum dq_k^2`` and the structural dissipation ``D = sum 2 zeta_k w_k dq_k^2`` of the modes."""
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    return (0.5 * (q * q) @ p.omega2, 0.5 * np.sum(dq * dq, axis=-1), (dq * dq) @ p.damping)


def modal_acceleration(p: ModalParameters, q, dq, Omega, dOmega, Q) -> np.ndarray:
    """``q''`` from Eq. 18 with modal damping."""
    return (inertial_forces(p, Omega, dOmega) + np.asarray(Q, dtype=float)
            - p.damping * np.asarray(dq) - modal_stiffness(p, Omega) * np.asarray(q))


class ModalIntegrator:
    """Eq. 18 advanced over communication steps from sampled inputs.

    Inputs ``u = (Omega[3], dOmega[3], Q[n])`` are given once per step. ``inputs_at_step_end``
    says which instant they belong to: the start of the step (FMI semantics, a Jacobi master) or
    its end (a Gauss-Seidel master that has already advanced the upstream FMUs). Each sample is
    turned into the coefficients of Eq. 18 (stiffness, inertial force, total force per mode),
    and those are interpolated in time. With ``Q_step_mean`` the ``Q`` of a sample is the mean
    over the step that ends at the sample's instant; it is read back by CellMeans and added to the
    interpolated inertial force.
    """

    def __init__(self, params: ModalParameters, q0=None, dq0=None, input_order: int = 2,
                 substeps: int = 1, inputs_at_step_end: bool = False, Q_step_mean: bool = False):
        n = params.n_modes
        self.params = params
        self.input_order = int(input_order)
        self.substeps = int(substeps)
        self.inputs_at_step_end = bool(inputs_at_step_end)
        self.Q_step_mean = bool(Q_step_mean)
        self.t = 0.0
        self.q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.dq = np.zeros(n) if dq0 is None else np.array(dq0, dtype=float)
        # rows: stiffness, inertial force, total force (inertial force again with Q_step_mean)
        self.inputs = SampleHistory(self.input_order, 3 * n)
        self.Q_means = CellMeans(self.input_order, n) if self.Q_step_mean else None
        self.ddq = np.zeros(n)
        self.Q_inertial = np.zeros(n)
        self._damping = params.damping.tolist()
        self._max_damping = max(self._damping, default=0.0)
        self._fractions: dict = {}

    @property
    def sample_t(self) -> list[float]:
        return self.inputs.times

    @property
    def samples(self) -> np.ndarray:
        return self.inputs.rows

    # --- state, for FMU state save/restore -----------------------------------------------
    def get_state(self) -> dict:
        state = {"t": self.t, "q": self.q.copy(), "dq": self.dq.copy(), "ddq": self.ddq.copy(),
                 "Q_inertial": self.Q_inertial.copy(), "sample_t": np.array(self.inputs.times),
                 "samples": self.inputs.rows.copy()}
        if self.Q_means is not None:
            state.update({f"Q_means.{k}": v for k, v in self.Q_means.get_state().items()})
        return state

    def set_state(self, state: dict) -> None:
        self.t = float(state["t"])
        for k in ("q", "dq", "ddq", "Q_inertial"):
            setattr(self, k, np.array(state[k], dtype=float))
        self.inputs.times = [float(x) for x in state["sample_t"]]
        self.inputs.rows = np.array(state["samples"], dtype=float)
        if self.Q_means is not None:
            self.Q_means.set_state({k: state[f"Q_means.{k}"] for k in ("ends", "means", "start_value")})

    # --- stepping ------------------------------------------------------------------------
    def coefficients(self, u) -> np.ndarray:
        """Eq. 18 at one instant: ``(w^2 - Omega_x^2 - Omega_y^2, inertial force, total force)``;
        with ``Q_step_mean`` the last block leaves ``Q`` out (it is not a value at this instant)."""
        u = np.asarray(u, dtype=float)
        Om, dOm = u[0:3], u[3:6]
        inertial = inertial_forces(self.params, Om, dOm)
        total = inertial if self.Q_step_mean else inertial + u[6:]
        return np.concatenate([modal_stiffness(self.params, Om), inertial, total])

    def _add_sample(self, t: float, u) -> None:
        self.inputs.add(t, self.coefficients(u))
        if self.Q_means is not None:
            self.Q_means.add(t, np.asarray(u, dtype=float)[6:])

    def _interpolate(self, t: float, h: float, fractions: np.ndarray) -> np.ndarray:
        """The coefficients at ``t + h*fractions``, shape (len, 3n)."""
        rows = self.inputs.at(t, h, fractions)
        if self.Q_means is not None:
            n = self.params.n_modes
            rows[:, 2 * n:] += self.Q_means.at(t, h, fractions)
        return rows

    def substeps_for(self, h: float) -> int:
        """RK4 substeps for a step ``h``: at least ``substeps``, and enough that every mode's
        ``h_sub * (sqrt(|stiffness|) + damping)`` stays below RK4_STEP_LIMIT (RK4 is stable up to
        2.83 for an undamped oscillator; 1 keeps its phase error per substep below 1 %)."""
        n = self.params.n_modes
        rate = math.sqrt(max(map(abs, self.samples[:, :n].ravel().tolist()))) + self._max_damping
        needed = math.ceil(h * rate / RK4_STEP_LIMIT)
        if needed > MAX_SUBSTEPS:
            k = int(np.argmax(np.abs(self.samples[:, :n]).max(axis=0)))
            raise ValueError(f"a step of {h:g} s is too long for mode {k + 1} "
                             f"({self.params.omega[k] / (2 * math.pi):.4g} Hz): it would need {needed} RK4 substeps "
                             f"(at most {MAX_SUBSTEPS}); the largest step it can take is "
                             f"{MAX_SUBSTEPS * RK4_STEP_LIMIT / rate:.3g} s")
        return max(self.substeps, needed)

    def _set_outputs(self, last: list) -> None:
        """``Q_inertial`` and ``ddq`` (Eq. 18) from the coefficients at the step's end, a list."""
        n = self.params.n_modes
        self.Q_inertial = np.array(last[n:2 * n])
        self.ddq = np.array([last[2 * n + k] - c * v - last[k] * q
                             for k, (q, v, c) in enumerate(zip(self.q.tolist(), self.dq.tolist(), self._damping))])

    def start(self, t0: float, u0) -> None:
        """Initial inputs at ``t0``; outputs become valid."""
        self.t = float(t0)
        self.inputs.clear()
        self.inputs.add(self.t, self.coefficients(u0))
        if self.Q_means is not None:
            self.Q_means.start(self.t, np.asarray(u0, dtype=float)[6:])
        self._set_outputs(self._interpolate(self.t, 1.0, np.zeros(1))[0].tolist())

    def step(self, t: float, h: float, u) -> None:
        """Advance from ``t`` to ``t + h`` with the inputs ``u`` of this step (classical RK4)."""
        self._add_sample(t + h if self.inputs_at_step_end else t, u)
        m, n = self.substeps_for(h), self.params.n_modes
        fractions = self._fractions.get(m)
        if fractions is None:
            fractions = self._fractions[m] = np.arange(2 * m + 1) / (2.0 * m)
        cols = self._interpolate(t, h, fractions).T.tolist()   # per column: substep starts, middles, ends
        hs = h / m
        q_new, dq_new = [], []
        # Scalar loops: for a handful of modes plain floats beat numpy's per-call overhead.
        for k, (q, v, c) in enumerate(zip(self.q.tolist(), self.dq.tolist(), self._damping)):
            gk, fk = cols[k], cols[2 * n + k]
            for j in range(m):
                g0, gm, g1 = gk[2 * j], gk[2 * j + 1], gk[2 * j + 2]
                f0, fm, f1 = fk[2 * j], fk[2 * j + 1], fk[2 * j + 2]
                a1 = f0 - c * v - g0 * q
                q2, v2 = q + 0.5 * hs * v, v + 0.5 * hs * a1
                a2 = fm - c * v2 - gm * q2
                q3, v3 = q + 0.5 * hs * v2, v + 0.5 * hs * a2
                a3 = fm - c * v3 - gm * q3
                q4, v4 = q + hs * v3, v + hs * a3
                a4 = f1 - c * v4 - g1 * q4
                q, v = (q + hs / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
                        v + hs / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))
            q_new.append(q)
            dq_new.append(v)
        self.q, self.dq, self.t = np.array(q_new), np.array(dq_new), t + h
        self._set_outputs([col[-1] for col in cols])
