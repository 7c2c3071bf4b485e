"""Modal structure FMU: Eq. 18 with modal damping, integrated inside the FMU."""
from __future__ import annotations

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..modal import ModalIntegrator, ModalParameters
from ..wing import WingModel
from ._base import FlapFsiSlave, require, require_finite


class ModalStructure(FlapFsiSlave):
    description = ("Modal response of a flapping wing, Eq. 18: centrifugal softening, Euler and "
                   "centrifugal forcing, aerodynamic modal forces, modal damping")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.wing = WingModel.load(self.resource("wing.npz"))
        n = self.wing.n_modes
        self.f_n = self.wing.f_n.copy()
        self.zeta = self.wing.zeta.copy()
        self.q0 = np.zeros(n)
        self.dq0 = np.zeros(n)
        self.input_order = 2
        self.substeps = 1
        self.inputs_at_step_end = False
        self.Omega = np.zeros(3)
        self.dOmega = np.zeros(3)
        self.Q = np.zeros(n)
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self.ddq = np.zeros(n)
        self.Q_inertial = np.zeros(n)
        self.integrator = None

        self.vector("f_n", "parameter", "fixed", "Hz", "Natural frequency")
        self.vector("zeta", "parameter", "fixed", "1", "Modal damping ratio")
        self.vector("q0", "parameter", "fixed", "m.sqrt(kg)", "Initial modal response")
        self.vector("dq0", "parameter", "fixed", "m.sqrt(kg)/s", "Initial modal velocity")
        self.integer("input_order", "fixed",
                     "Degree of the polynomial through the last input samples used within a step (0, 1 or 2)")
        self.integer("substeps", "fixed", "RK4 substeps per communication step")
        self.boolean("inputs_at_step_end", "fixed",
                     "Inputs set before doStep(t, h) are the values at t + h (Gauss-Seidel master); "
                     "false: at t (FMI semantics)")
        self.vector("Omega", "input", "continuous", "rad/s", "Angular velocity in the wing frame")
        self.vector("dOmega", "input", "continuous", "rad/s2", "Time derivative of Omega")
        self.vector("Q", "input", "continuous", "N/sqrt(kg)", "Aerodynamic modal force")
        self.vector("q", "output", "continuous", "m.sqrt(kg)", "Modal response")
        self.vector("dq", "output", "continuous", "m.sqrt(kg)/s", "Modal velocity")
        self.vector("ddq", "output", "continuous", "m.sqrt(kg)/s2", "Modal acceleration")
        self.vector("Q_inertial", "output", "continuous", "N/sqrt(kg)",
                    "Inertial-elastic modal force: dOmega.b_k - Omega_z*(Omega.a_k)")

    def _inputs(self) -> np.ndarray:
        require_finite(Omega=self.Omega, dOmega=self.dOmega, Q=self.Q)
        return np.concatenate([self.Omega, self.dOmega, self.Q])

    def _publish(self) -> None:
        it = self.integrator
        self.q[:], self.dq[:], self.ddq[:], self.Q_inertial[:] = it.q, it.dq, it.ddq, it.Q_inertial

    def initialize(self) -> None:
        require_finite(f_n=self.f_n, zeta=self.zeta, q0=self.q0, dq0=self.dq0)
        for k, (f, z) in enumerate(zip(self.f_n, self.zeta)):
            require(f > 0, f"f_n[{k + 1}] = {float(f)!r} Hz: natural frequencies must be positive")
            require(z >= 0, f"zeta[{k + 1}] = {float(z)!r}: damping ratios cannot be negative")
        require(self.input_order in (0, 1, 2), f"input_order = {self.input_order!r}: expected 0, 1 or 2")
        require(self.substeps >= 1, f"substeps = {self.substeps!r}: expected at least 1")
        params = ModalParameters.from_wing(self.wing, f_n=self.f_n, zeta=self.zeta)
        self.integrator = ModalIntegrator(params, self.q0, self.dq0, input_order=self.input_order,
                                          substeps=self.substeps,
                                          inputs_at_step_end=self.inputs_at_step_end)
        self.integrator.start(self.start_time, self._inputs())
        self._publish()

    def advance(self, t: float, h: float) -> None:
        self.integrator.step(t, h, self._inputs())
        self._publish()
