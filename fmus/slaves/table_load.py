"""Table aerodynamic load FMU: modal forces from one wingbeat of tabulated loads (Eq. 16)."""
from __future__ import annotations

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..aero_models import TableModel
from ..aero_table import read_table
from ..sampled import GAUSS_FRACTIONS, GAUSS_WEIGHTS
from ._base import FlapFsiSlave, require, require_finite


class TableLoad(FlapFsiSlave):
    description = TableModel.description
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.wing = self.carried_wing()
        n = self.wing.n_modes
        self._table = None

        self.string("table", "fixed", "Table file (CSV, docs/tables.md); empty: the table shipped in the FMU", start="")
        self.real("f", "parameter", "tunable", "Hz", "Flap frequency: the table's wingbeat lasts 1/f",
                  min=0.01, max=1000.0, why="a flap frequency; insects flap at about 5 to 1000 Hz", start=25.0)
        self.real("phase", "parameter", "tunable", "1", "Wingbeat fraction of the table at t = 0",
                  min=-1.0, max=1.0, why="a fraction of one wingbeat", start=0.0)
        self.vector("Omega", "input", "continuous", "rad/s", "Angular velocity in the wing frame (not used)",
                    start=np.zeros(3))
        self.vector("dOmega", "input", "continuous", "rad/s2", "Time derivative of Omega (not used)", start=np.zeros(3))
        self.vector("Q", "output", "continuous", "N/sqrt(kg)", "Aerodynamic modal force (Eq. 16)", start=np.zeros(n))
        self.vector("Q_mean", "output", "continuous", "N/sqrt(kg)",
                    "Mean of Q over the last communication step (for a structure with Q_step_mean)", start=np.zeros(n))
        self.real("F_N", "output", "continuous", "N", "Total normal force of the table (0 if it has none)", start=0.0)

    def _aero_model(self) -> TableModel:
        require_finite(f=self.f, phase=self.phase)
        require(self.f > 0, f"f = {self.f!r} Hz: the flap frequency must be positive")
        return TableModel(self._table, self.f, self.phase)

    def _evaluate(self, t: float) -> None:
        Q, self.F_N, _ = self._aero_model().loads(t=t)
        self.Q[:] = Q

    def _load_table(self) -> None:
        path = self.table or str(self.resource("table.csv"))
        if not self.table and not self.resource("table.csv").exists():
            raise ValueError("table: no table file given, and none is shipped in this FMU")
        if self._table is None or self._table.path != path:
            self._table = read_table(path, self.wing)

    def restored(self) -> None:
        super().restored()
        if self.initialized:
            self._load_table()

    def initialize(self) -> None:
        self._table = None
        self._load_table()
        self._evaluate(self.start_time)
        self.Q_mean[:] = self.Q

    def advance(self, t: float, h: float) -> None:
        self._evaluate(t + h)
        Q = self._aero_model().loads(t=t + h * GAUSS_FRACTIONS).Q
        self.Q_mean[:] = GAUSS_WEIGHTS @ Q
