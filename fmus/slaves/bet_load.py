"""Blade-element aerodynamic load FMU: Eqs. 19-26 per strip, projected on the modes by Eq. 16."""
from __future__ import annotations

from dataclasses import fields

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..aero_models import BetModel
from ..aero_registry import AERO_MODELS
from ..bet import AeroCoefficients, blade_elements
from ..sampled import SampleHistory
from ._base import FlapFsiSlave, all_finite, require, require_finite

DEFAULTS = AeroCoefficients()
MAX_STRIPS = 2000


class BetLoad(FlapFsiSlave):
    """The FMU of an aerodynamic model of the BET family (``MODEL``, a name of
    fmus.aero_registry.AERO_MODELS): its loads, step means and physical results come from the
    model, the FMI variables and their checks from here. fmus.build makes a subclass of it for
    each registered model of the family."""

    MODEL = "bet"
    description = BetModel.description
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)
    INPUTS = ("Omega", "dOmega", "V_inf", "q", "dq", "ddq")
    # refresh(): the instantaneous loads follow the inputs set; Q_mean is the last step's mean
    FEEDTHROUGH = dict.fromkeys(("Q", "F_N", "F_w", "M_w", "P_aero"), INPUTS)
    STATE = FlapFsiSlave.STATE | {"history.times": "f8[]", "history.rows": "f8[,]"}    # hidden: the input samples

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.wing = self.carried_wing()
        n = self.wing.n_modes
        # The inputs are views of one row, the sample the step mean keeps: Omega, dOmega, V_inf,
        # q, dq, ddq (restoring a state writes into them, never rebinds them).
        self._inputs = np.zeros(9 + 3 * n)
        self._elements = None
        self._aero_now = None
        self._loads_now = None        # () -> the strip loads of the instant Q belongs to
        # the input samples, for the step mean: Omega, dOmega, V_inf, q, dq, ddq
        self.history = SampleHistory(2, 9 + 3 * n)

        self.integer("n_strips", "fixed", "Number of blade elements (strips of equal width)", min=1,
                     max=MAX_STRIPS, why="more strips cost time and memory without changing the loads", start=20)
        self.real("rho", "parameter", "tunable", "kg/m3", "Fluid density (0 for vacuum)", min=0.0, max=2000.0,
                  why="a fluid: 0 is vacuum, air 1.2, water 1000", start=DEFAULTS.rho)
        for name, text in (("CLmax", "Maximum lift coefficient (Eq. 20)"),
                           ("CDmax", "Maximum drag coefficient (Eq. 21)"),
                           ("CD0", "Drag coefficient at zero angle of attack (Eq. 21)")):
            self.real(name, "parameter", "tunable", "1", text, min=0.0, max=10.0,
                      why="an aerodynamic coefficient: not negative, measured ones are below 4", start=getattr(DEFAULTS, name))
        self.boolean("two_way", "fixed", "Two-way BET: the wing's elastic twist, normal velocity and "
                     "acceleration (inputs q, dq, ddq) act on the air; false: rigid wing, one way", start=False)
        self.boolean("inputs_at_step_end", "fixed",
                     "Inputs set before doStep(t, h) are the values at t + h (Gauss-Seidel master); "
                     "false: at t (FMI semantics). Only Q_mean depends on it", start=False)
        row = self._inputs
        self.vector("Omega", "input", "continuous", "rad/s", "Angular velocity in the wing frame", start=row[0:3])
        self.vector("dOmega", "input", "continuous", "rad/s2", "Time derivative of Omega", start=row[3:6])
        self.vector("V_inf", "input", "continuous", "m/s", "Air velocity relative to the hinge in the wing frame "
                    "(forward flight; 0: hover)", start=row[6:9])
        self.vector("q", "input", "continuous", "m.sqrt(kg)", "Modal response (two-way only)", start=row[9:9 + n])
        self.vector("dq", "input", "continuous", "m.sqrt(kg)/s", "Modal velocity (two-way only)",
                    start=row[9 + n:9 + 2 * n])
        self.vector("ddq", "input", "continuous", "m.sqrt(kg)/s2", "Modal acceleration (two-way only)",
                    start=row[9 + 2 * n:9 + 3 * n])
        self.vector("Q", "output", "continuous", "N/sqrt(kg)", "Aerodynamic modal force (Eq. 16)", start=np.zeros(n))
        self.vector("Q_mean", "output", "continuous", "N/sqrt(kg)",
                    "Mean of Q over the last communication step (its input samples' polynomial; "
                    "for a structure with Q_step_mean, docs/coupling.md)", start=np.zeros(n))
        self.real("F_N", "output", "continuous", "N", "Total aerodynamic normal force incl. added mass", start=0.0)
        # Physical results (docs/conventions.md), worked out only when a master reads them: no state
        self.vector("F_w", "output", "continuous", "N", "Aerodynamic force on the wing, wing frame (strip forces summed)",
                    start=np.zeros(3), state=False)
        self.vector("M_w", "output", "continuous", "N.m", "Aerodynamic moment about the hinge, wing frame",
                    start=np.zeros(3), state=False)
        self.real("P_aero", "output", "continuous", "W", "Aerodynamic power: the rate at which the wing does work on the air",
                  start=0.0, state=False)
        self.derive_outputs(("F_w", "M_w", "P_aero"), self._physical)

    def _coefficients(self) -> AeroCoefficients:
        return AERO_MODELS[self.MODEL].coefficients({f.name: getattr(self, f.name) for f in fields(AeroCoefficients)})

    def _aero(self):
        """The model of the current coefficients and strips (made anew only when either changed)."""
        model = self._aero_now
        if model is None or model.coef is not self._coef or model.elements is not self._elements:
            model = self._aero_now = AERO_MODELS[self.MODEL](self.wing, self._coef, elements=self._elements)
        return model

    def _prepare(self) -> None:
        """Coefficients up to date with the parameters; the inputs finite (else refused by name)."""
        if self.parameters_changed:
            self._coef = self._coefficients()
            self.parameters_changed = False
        self.inputs_changed = False
        if not all_finite(self._inputs if self.two_way else self._inputs[:9]):
            require_finite(Omega=self.Omega, dOmega=self.dOmega, V_inf=self.V_inf)
            if self.two_way:
                require_finite(q=self.q, dq=self.dq, ddq=self.ddq)

    def _evaluate(self) -> None:
        self._prepare()
        model = self._aero()
        elastic = model.elastic_motion(self.q, self.dq, self.ddq) if self.two_way else None
        with np.errstate(all="ignore"):       # an overflow is refused by check_outputs, with its inputs
            loads = model.strip_loads(self.Omega, self.dOmega, elastic, self.V_inf)
            Q, self.F_N = model.modal_forces(loads)
        self.Q[:] = Q
        self._loads_now = lambda: loads
        self.outputs_changed()

    def _physical(self) -> None:
        """F_w, M_w, P_aero of the instant Q belongs to (the inputs last set), from the strip
        loads Q was worked out from (after a restored state, from those inputs again)."""
        model = self._aero()
        with np.errstate(all="ignore"):
            if self._loads_now is None:
                elastic = model.elastic_motion(self.q, self.dq, self.ddq) if self.two_way else None
                loads = model.strip_loads(self.Omega, self.dOmega, elastic, self.V_inf)
            else:
                loads = self._loads_now()
            F_w, M_w, self.P_aero = model.wing_loads(loads, self.Omega, self.V_inf, self.dq if self.two_way else None)
        self.F_w[:], self.M_w[:] = F_w, M_w

    def _sample(self, t: float) -> None:
        self.history.add(t, self._inputs)

    def refresh(self) -> None:
        # Q and F_N follow the inputs at once (direct feedthrough): a master that sets Omega and
        # then reads Q gets the load of that Omega, without a step.
        if self._elements is not None and self.failure is None:
            self._evaluate()

    def rewound(self) -> None:
        super().rewound()
        self._loads_now = None

    def restored(self) -> None:
        super().restored()
        if not self.initialized:
            self._elements = None
        elif self._elements is None or self._elements.n_strips != self.n_strips:
            self._elements = self._blade_elements()

    def _blade_elements(self):
        n = self.n_strips
        return self.from_resource("wing.npz", ("blade_elements", n), lambda: blade_elements(self.wing, n))

    def initialize(self) -> None:
        require(self.n_strips >= 1, f"n_strips = {self.n_strips!r}: needs at least one strip")
        self._elements = self._blade_elements()
        self._evaluate()
        self.history.clear()
        self._sample(self.start_time)
        self.Q_mean[:] = self.Q

    def advance(self, t: float, h: float) -> None:
        # Q and F_N now, and their means over the step, from one vectorised evaluation.
        self._prepare()
        self._sample(t + h if self.inputs_at_step_end else t)
        history = self.history
        with np.errstate(all="ignore"):     # an overflow is refused by check_outputs, with its inputs
            Q_mean, _, Q, self.F_N, self._loads_now = self._aero().step_mean_forces(
                lambda f: history.at(t, h, f), self.two_way, now=1.0 if self.inputs_at_step_end else 0.0, instant=True)
        self.Q[:] = Q
        self.Q_mean[:] = Q_mean
        self.outputs_changed()

    def state_part(self, name: str):
        if name.startswith("history."):
            return np.array(getattr(self.history, name.split(".", 1)[1]), dtype=float)
        return super().state_part(name)

    def restore_part(self, values: dict, trusted: bool = False) -> None:
        super().restore_part(values, trusted)
        times, rows = values["history.times"], values["history.rows"]
        if not trusted and (times.ndim != 1 or rows.shape != (times.size, self.history.rows.shape[1])
                            or times.size > 3):
            raise ValueError("fields 'history.times', 'history.rows': inconsistent shapes")
        self.history.times = [float(x) for x in times]
        self.history.rows = np.array(rows, dtype=float)
