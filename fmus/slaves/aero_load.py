"""The aerodynamic load FMU of every aerodynamic model: the model's loads projected on the modes
(Eq. 16), its step means and, for a model with strips, its physical results.

One slave for every model of fmus.aero_registry.AERO_MODELS (``MODEL`` names it; fmus.build makes
a subclass per model): the model says what the FMU declares (its parameters, the inputs it reads,
whether it has strips) and computes; the FMI variables, their checks, the input samples and the
FMU state are here.
"""
from __future__ import annotations

import numpy as np
from pythonfmu.default_experiment import DefaultExperiment

from ..aero_registry import AERO_MODELS
from ..sampled import SampleHistory
from ._base import FlapFsiSlave, all_finite, require_finite

# The inputs an aerodynamic model may read, in the order of the input row: (unit, width: 3 or
# the number of modes).
INPUTS = {"Omega": ("rad/s", 3), "dOmega": ("rad/s2", 3), "V_inf": ("m/s", 3),
          "q": ("m.sqrt(kg)", None), "dq": ("m.sqrt(kg)/s", None), "ddq": ("m.sqrt(kg)/s2", None)}
ELASTIC = ("q", "dq", "ddq")        # read by a two-way model only


class AeroLoad(FlapFsiSlave):
    """The FMU of the aerodynamic model ``MODEL`` (a name of AERO_MODELS)."""

    MODEL = "bet"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.08, step_size=4e-4)
    STATE = FlapFsiSlave.STATE | {"history.times": "f8[]", "history.rows": "f8[,]"}    # hidden: the input samples

    def __init_subclass__(cls, **kwargs):
        """A model's FMU class: its description and feedthrough the model's, unless it says its own."""
        super().__init_subclass__(**kwargs)
        model = AERO_MODELS[cls.MODEL]
        if "description" not in cls.__dict__:
            cls.description = model.description
        if "FEEDTHROUGH" not in cls.__dict__:
            cls.FEEDTHROUGH = cls.feedthrough(model)

    @staticmethod
    def feedthrough(model) -> dict:
        """refresh(): a model of the motion (one with strips) follows the inputs set at once (Q_mean
        is the last step's); a table follows time alone."""
        return {} if not model.strips else dict.fromkeys(("Q", "F_N", "F_w", "M_w", "P_aero"), tuple(model.inputs))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = AERO_MODELS[self.MODEL]
        self.wing = self.carried_wing()
        n = self.wing.n_modes
        widths = [w or n for name, (_, w) in INPUTS.items() if name in self.model.inputs]
        # The inputs are views of one row, the sample the step means keep (restoring a state
        # writes into them, never rebinds them).
        self._inputs = np.zeros(sum(widths))
        self._rigid = sum(w for name, w in zip((x for x in INPUTS if x in self.model.inputs), widths)
                          if name not in ELASTIC)
        self.history = SampleHistory(2, self._inputs.size)
        self._aero_now = None         # the model of the current parameters (after initialisation)
        self._loads_now = None        # () -> the strip loads of the instant Q belongs to
        self.two_way = self.inputs_at_step_end = False

        for p in self.model.fmu_parameters:
            if p.kind == "Real":
                self.real(p.name, "parameter", p.variability, p.unit, p.description, min=p.min, max=p.max,
                          why=p.why, start=p.start)
            elif p.kind == "Integer":
                self.integer(p.name, p.variability, p.description, min=p.min, max=p.max, why=p.why, start=p.start)
            elif p.kind == "Boolean":
                self.boolean(p.name, p.variability, p.description, start=p.start)
            else:
                self.string(p.name, p.variability, p.description, start=p.start)
        at = 0
        for name, (unit, width) in INPUTS.items():
            if name in self.model.inputs:
                width = width or n
                self.vector(name, "input", "continuous", unit, self.model.inputs[name],
                            start=self._inputs[at:at + width])
                at += width
        self.vector("Q", "output", "continuous", "N/sqrt(kg)", "Aerodynamic modal force (Eq. 16)", start=np.zeros(n))
        self.vector("Q_mean", "output", "continuous", "N/sqrt(kg)", self.model.texts["Q_mean"], start=np.zeros(n))
        self.real("F_N", "output", "continuous", "N", self.model.texts["F_N"], start=0.0)
        if self.model.strips:
            # Physical results (docs/conventions.md), worked out only when a master reads them: no state
            self.vector("F_w", "output", "continuous", "N", "Aerodynamic force on the wing, wing frame (strip forces "
                        "summed)", start=np.zeros(3), state=False)
            self.vector("M_w", "output", "continuous", "N.m", "Aerodynamic moment about the hinge, wing frame",
                        start=np.zeros(3), state=False)
            self.real("P_aero", "output", "continuous", "W", "Aerodynamic power: the rate at which the wing does work "
                      "on the air", start=0.0, state=False)
            self.derive_outputs(("F_w", "M_w", "P_aero"), self._physical)

    # --- the model --------------------------------------------------------------------------
    def _aero(self):
        """The model of the current parameters (made anew only when they changed)."""
        if self.parameters_changed or self._aero_now is None:
            values = {p.name: getattr(self, p.name) for p in self.model.fmu_parameters}
            self._aero_now = self.model.build(self.wing, values, self._aero_now, self.resource,
                                              lambda what, make: self.from_resource("wing.npz", what, make))
            self.parameters_changed = False
        return self._aero_now

    def _checked_inputs(self) -> None:
        """The inputs the model reads finite, else refused by name."""
        self.inputs_changed = False
        if not all_finite(self._inputs if self.two_way else self._inputs[:self._rigid]):
            require_finite(**{name: getattr(self, name) for name in self.model.inputs
                              if self.two_way or name not in ELASTIC})

    def _elastic(self, model):
        return model.elastic_motion(self.q, self.dq, self.ddq) if self.two_way else None

    def _evaluate(self, t: float | None = None) -> None:
        """Q and F_N of the inputs set now (a model of time: at ``t``)."""
        model = self._aero()
        self._checked_inputs()
        with np.errstate(all="ignore"):       # an overflow is refused by check_outputs, with its inputs
            loads = model.loads(self.Omega, self.dOmega, getattr(self, "V_inf", None), self._elastic(model), t=t)
        self.Q[:] = loads.Q
        self.F_N = loads.F_N
        self._loads_now = lambda: loads.strips
        self.outputs_changed()

    def _physical(self) -> None:
        """F_w, M_w, P_aero of the instant Q belongs to (the inputs last set), from the strip
        loads Q was worked out from (after a restored state, from those inputs again)."""
        model = self._aero()
        with np.errstate(all="ignore"):
            if self._loads_now is None:
                loads = model.loads(self.Omega, self.dOmega, self.V_inf, self._elastic(model)).strips
            else:
                loads = self._loads_now()
            F_w, M_w, self.P_aero = model.wing_loads(loads, self.Omega, self.V_inf, self.dq if self.two_way else None)
        self.F_w[:], self.M_w[:] = F_w, M_w

    def _sample(self, t: float) -> None:
        self.history.add(t, self._inputs)

    # --- FMI ----------------------------------------------------------------------------------
    def refresh(self) -> None:
        # Q and F_N follow the inputs at once (direct feedthrough): a master that sets Omega and
        # then reads Q gets the load of that Omega, without a step.
        if self.FEEDTHROUGH and self.initialized and self.failure is None:
            self._evaluate()

    def rewound(self) -> None:
        super().rewound()
        self._loads_now = None

    def restored(self) -> None:
        super().restored()                 # the model is made again from the restored parameters when used
        self._loads_now = None
        if not self.initialized:
            self._aero_now = None

    def initialize(self) -> None:
        self._aero_now = None
        self._evaluate(self.start_time)
        self.history.clear()
        self._sample(self.start_time)
        self.Q_mean[:] = self.Q

    def advance(self, t: float, h: float) -> None:
        # Q and F_N now, and their means over the step, from one vectorised evaluation.
        model = self._aero()
        self._checked_inputs()
        self._sample(t + h if self.inputs_at_step_end else t)
        history = self.history
        with np.errstate(all="ignore"):     # an overflow is refused by check_outputs, with its inputs
            Q_mean, _, Q, self.F_N, self._loads_now = model.step_mean_forces(
                lambda f: history.at(t, h, f), self.two_way, now=1.0 if self.inputs_at_step_end else 0.0,
                instant=True, t=t, h=h)
        self.Q[:] = Q
        self.Q_mean[:] = Q_mean
        self.outputs_changed()

    # --- the hidden state: the input samples ------------------------------------------------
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
