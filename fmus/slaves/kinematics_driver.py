"""Kinematics driver FMU: roll, pitch and yaw as Fourier series or a measured table; Euler angles,
Omega and dOmega (Eq. 1); in forward flight the air's velocity V_inf in the wing frame."""
from __future__ import annotations

import math

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..kinematics import ANGLES, HARMONICS, FourierKinematics, air_velocity, default_parameters, kinematics_table
from ._base import FlapFsiSlave, require

F_MIN, F_MAX = 0.01, 1000.0    # Hz
U_MAX = 100.0                  # m/s
SERIES = [name for name in default_parameters() if name != "f"]


class KinematicsDriver(FlapFsiSlave):
    description = ("Flapping kinematics: eta(t) = eta_mean + sum_n eta_n sin(2 pi n f t + phi_eta_n), or a measured "
                   "table; Omega by Eq. 1; forward flight at U through still air: V_inf = -R^T U")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = default_parameters()
        # The vector outputs are views of one row, written at once each step.
        self._vectors = np.zeros(9)
        self._hover = True            # U = 0: no air speed to turn into the wing frame

        self.real("f", "parameter", "tunable", "Hz", "Flap frequency", min=F_MIN, max=F_MAX,
                  why="a flap frequency; insects flap at about 5 to 1000 Hz", start=defaults["f"])
        for eta in ANGLES:
            self.real(f"{eta}_mean", "parameter", "tunable", "rad", f"Mean of {eta}", min=-math.pi, max=math.pi,
                      why="a mean angle of at most 180 deg either way", start=defaults[f"{eta}_mean"])
            for n in range(1, HARMONICS + 1):
                amp, phase = (f"{eta}0", f"phi_{eta}") if n == 1 else (f"{eta}_{n}", f"phi_{eta}_{n}")
                self.real(amp, "parameter", "tunable", "rad", f"Amplitude of harmonic {n} of {eta}",
                          min=-math.pi, max=math.pi, why="an amplitude of at most 180 deg either way", start=defaults[amp])
                self.real(phase, "parameter", "tunable", "rad", f"Phase of harmonic {n} of {eta}",
                          min=-2 * math.pi, max=2 * math.pi, why="a phase within one turn either way",
                          start=defaults[phase])
        self.string("table", "fixed", "Kinematics table (CSV: wingbeat_fraction, alpha, beta, gamma in degrees); "
                    "empty: the table shipped in the FMU if there is one, else the Fourier parameters", start="")
        self.vector("U", "parameter", "tunable", "m/s", "Velocity of the hinge through still air, in XYZ "
                    "(forward flight; 0: hover)", min=-U_MAX, max=U_MAX, why="a flight speed", start=np.zeros(3))
        self.real("alpha", "output", "continuous", "rad", "Roll angle about X", start=0.0)
        self.real("beta", "output", "continuous", "rad", "Pitch angle about y''", start=0.0)
        self.real("gamma", "output", "continuous", "rad", "Yaw angle about z'", start=0.0)
        row = self._vectors
        self.vector("Omega", "output", "continuous", "rad/s", "Angular velocity in the wing frame (Eq. 1)", start=row[0:3])
        self.vector("dOmega", "output", "continuous", "rad/s2", "Time derivative of Omega", start=row[3:6])
        self.vector("V_inf", "output", "continuous", "m/s", "Air velocity relative to the hinge, in the wing frame",
                    start=row[6:9])
        self._motion = None
        self._table, self._table_path = None, None
        self._evaluate(0.0)

    def _table_file(self) -> str:
        """The table in use: the ``table`` parameter, else the one shipped in the FMU (if any)."""
        if self.table:
            return self.table
        shipped = self.resource("kinematics.csv")
        return str(shipped) if shipped.exists() else ""

    def _kinematics(self):
        path = self._table_file()
        if path:
            if self._table is None or self._table_path != path:
                self._table, self._table_path = kinematics_table(path, self.f), path
            return self._table.with_parameter("f", self.f)
        return FourierKinematics({name: getattr(self, name) for name in ["f", *SERIES]})

    def _evaluate(self, t: float) -> None:
        if self.parameters_changed:
            self._motion = self._kinematics()
            self._hover = not self.U.any()
            self.parameters_changed = False
        angles, Omega, dOmega = self._motion.state(t)
        self.alpha, self.beta, self.gamma = angles
        self._vectors[:] = Omega + dOmega + ((0.0, 0.0, 0.0) if self._hover else air_velocity(angles, self.U))

    def restored(self) -> None:
        super().restored()
        self._table = None

    def initialize(self) -> None:
        require(self.f > 0, f"f = {self.f!r} Hz: the flap frequency must be positive")
        self._evaluate(self.start_time)

    def advance(self, t: float, h: float) -> None:
        self._evaluate(t + h)
