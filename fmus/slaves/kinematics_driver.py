"""Kinematics driver FMU: harmonic roll, pitch and yaw; Euler angles, Omega and dOmega (Eq. 1)."""
from __future__ import annotations

import math

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..kinematics import HarmonicKinematics
from ._base import FlapFsiSlave, require, require_finite

HOVER = HarmonicKinematics()   # Table 3
F_MIN, F_MAX = 0.01, 1000.0    # Hz


class KinematicsDriver(FlapFsiSlave):
    description = "Harmonic flapping kinematics: eta(t) = eta0*sin(2*pi*f*t + phi_eta), Omega by Eq. 1"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)
    STATE = FlapFsiSlave.STATE | {name: "f8" for name in (
        "f", "alpha0", "beta0", "gamma0", "phi_alpha", "phi_beta", "phi_gamma", "alpha", "beta", "gamma")} | {
        "Omega": "f8[]", "dOmega": "f8[]"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in ("f", "alpha0", "beta0", "gamma0", "phi_alpha", "phi_beta", "phi_gamma"):
            setattr(self, name, getattr(HOVER, name))
        self.alpha = self.beta = self.gamma = 0.0
        self.Omega = np.zeros(3)
        self.dOmega = np.zeros(3)

        self.real("f", "parameter", "tunable", "Hz", "Flap frequency", min=F_MIN, max=F_MAX,
                  why="a flap frequency; insects flap at about 5 to 1000 Hz")
        for eta in ("alpha", "beta", "gamma"):
            self.real(f"{eta}0", "parameter", "tunable", "rad", f"Amplitude of {eta}", min=-math.pi, max=math.pi,
                      why="an amplitude of at most 180 deg either way")
        for eta in ("alpha", "beta", "gamma"):
            self.real(f"phi_{eta}", "parameter", "tunable", "rad", f"Phase of {eta}",
                      min=-2 * math.pi, max=2 * math.pi, why="a phase within one turn either way")
        self.real("alpha", "output", "continuous", "rad", "Roll angle about X")
        self.real("beta", "output", "continuous", "rad", "Pitch angle about y''")
        self.real("gamma", "output", "continuous", "rad", "Yaw angle about z'")
        self.vector("Omega", "output", "continuous", "rad/s", "Angular velocity in the wing frame (Eq. 1)")
        self.vector("dOmega", "output", "continuous", "rad/s2", "Time derivative of Omega")
        self._motion = None
        self._evaluate(0.0)

    def _kinematics(self) -> HarmonicKinematics:
        values = {n: getattr(self, n) for n in ("f", "alpha0", "beta0", "gamma0",
                                                "phi_alpha", "phi_beta", "phi_gamma")}
        require_finite(**values)
        require(values["f"] > 0, f"f = {values['f']!r} Hz: the flap frequency must be positive")
        return HarmonicKinematics(**values)

    def _evaluate(self, t: float) -> None:
        if self.parameters_changed:
            self._motion = self._kinematics()
            self.parameters_changed = False
        (self.alpha, self.beta, self.gamma), Omega, dOmega = self._motion.state(t)
        self.Omega[:] = Omega
        self.dOmega[:] = dOmega

    def initialize(self) -> None:
        self._evaluate(self.start_time)

    def advance(self, t: float, h: float) -> None:
        self._evaluate(t + h)

