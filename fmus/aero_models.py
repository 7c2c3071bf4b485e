"""Aerodynamic models behind one interface, and their registration.

An aerodynamic model turns the wing's motion into loads: ``loads(Omega, dOmega, V_inf, elastic)``
gives the modal force ``Q`` (Eq. 16), the total normal force, and the strips it came from;
``wing_loads`` the force, moment and power of those strips. The FMUs and the studies (direct
solution, reference, harmonic balance, Floquet, tables, UVLM) take a model, never a formula: a
new quasi-steady model is a class here beside ``BetModel`` (its physics in a module of its own)
and one line in ``fmus.aero_registry.AERO_MODELS``. The application imports these modules, not
``fmus.bet``.
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import NamedTuple, Protocol

import numpy as np

from . import bet
from .wing import WingModel

# What an application may use of the BET's definitions without importing fmus.bet.
AeroCoefficients = bet.AeroCoefficients
spanwise_force_centre = bet.spanwise_force_centre


class Parameter(NamedTuple):
    """One FMU parameter of a model, declared by the aerodynamic slave (fmus/slaves/aero_load.py)
    as it says: ``kind`` Real, Integer, Boolean or String."""

    name: str
    kind: str
    variability: str
    unit: str | None
    description: str
    start: object
    min: float | None = None
    max: float | None = None
    why: str | None = None


MAX_STRIPS = 2000
_COEFFICIENT = "an aerodynamic coefficient: not negative, measured ones are below 4"


class AeroLoads(NamedTuple):
    """One evaluation: ``Q`` (modes,) or (instants, modes), the total normal force ``F_N``, and the
    per-strip loads they were worked out from."""

    Q: np.ndarray
    F_N: float | np.ndarray
    strips: bet.StripLoads


class AeroModel(Protocol):
    """What every aerodynamic model gives (the blade-element theory is the first), and the FMU
    interface its slave (fmus/slaves/aero_load.py, one for every model) declares from it."""

    name: str
    model_identifier: str              # its FMU's model name
    description: str
    fmu_parameters: tuple[Parameter, ...]      # its FMU parameters, in their order
    inputs: dict[str, str]             # the FMU inputs it reads (aero_load.INPUTS names) -> their description
    texts: dict[str, str]              # its own description of an output (Q_mean, F_N), where it has one
    strips: bool                       # it gives strip loads: the FMU has F_w, M_w, P_aero
    files: dict[str, str]              # a String parameter naming a file -> the resource read when it is empty

    @classmethod
    def build(cls, wing, values: dict, previous, resource, made) -> AeroModel:
        """The model set by the parameter ``values``, reusing what ``previous`` holds that still
        fits; ``resource(name)`` a path in the FMU, ``made(what, make)`` kept for the process."""

    def loads(self, Omega, dOmega, V_inf=None, elastic=None, t=None) -> AeroLoads: ...
    def step_mean_forces(self, inputs, two_way: bool = False, now: float | None = None, instant: bool = False,
                         t: float = 0.0, h: float = 0.0): ...
    def wing_loads(self, strips, Omega, V_inf=None, dq=None) -> tuple[np.ndarray, np.ndarray, float]: ...


def bet_coefficients(values: dict) -> bet.AeroCoefficients:
    """The BET's ``rho``, ``CLmax``, ``CDmax`` and ``CD0`` from an FMU's parameter ``values`` (the
    defaults for those missing), checked: the one place that reads them by name."""
    given = {f.name: values[f.name] for f in fields(bet.AeroCoefficients) if f.name in values}
    for name, value in given.items():
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value!r} is not finite")
    coef = bet.AeroCoefficients(**{n: float(v) for n, v in given.items()})
    if coef.rho < 0:
        raise ValueError(f"rho = {coef.rho!r} kg/m3: the fluid density cannot be negative")
    if coef.CDmax < coef.CD0:
        raise ValueError(f"CDmax = {coef.CDmax!r} is below CD0 = {coef.CD0!r}: the drag at 90 deg "
                         "(Eq. 21) cannot be less than at zero angle of attack")
    return coef


class BetModel:
    """Quasi-steady blade-element theory with added mass (Eqs. 19-26), on ``n_strips`` strips.

    A model of the BET family (other coefficients, another lift law on the same strips) is a
    subclass: its ``name``, the ``model_identifier`` of its FMU (served by the BET slave,
    fmus/slaves/aero_load.py, which serves every model) and what it changes, registered in
    fmus/aero_registry.py."""

    name = "bet"
    model_identifier = "BetLoad"       # its FMU's model name (the slave class)
    parameters = ("n_strips", "rho", "CLmax", "CDmax", "CD0")
    description = ("Quasi-steady blade-element aerodynamics with added mass; modal forces Q_k (Eq. 16); "
                   "optionally two-way (the wing's elastic motion acts on the air)")
    _defaults = bet.AeroCoefficients()
    fmu_parameters = (
        Parameter("n_strips", "Integer", "fixed", None, "Number of blade elements (strips of equal width)", 20, 1,
                  MAX_STRIPS, "more strips cost time and memory without changing the loads"),
        Parameter("rho", "Real", "tunable", "kg/m3", "Fluid density (0 for vacuum)", _defaults.rho, 0.0, 2000.0,
                  "a fluid: 0 is vacuum, air 1.2, water 1000"),
        Parameter("CLmax", "Real", "tunable", "1", "Maximum lift coefficient (Eq. 20)", _defaults.CLmax, 0.0, 10.0,
                  _COEFFICIENT),
        Parameter("CDmax", "Real", "tunable", "1", "Maximum drag coefficient (Eq. 21)", _defaults.CDmax, 0.0, 10.0,
                  _COEFFICIENT),
        Parameter("CD0", "Real", "tunable", "1", "Drag coefficient at zero angle of attack (Eq. 21)", _defaults.CD0,
                  0.0, 10.0, _COEFFICIENT),
        Parameter("two_way", "Boolean", "fixed", None, "Two-way BET: the wing's elastic twist, normal velocity and "
                  "acceleration (inputs q, dq, ddq) act on the air; false: rigid wing, one way", False),
        Parameter("inputs_at_step_end", "Boolean", "fixed", None,
                  "Inputs set before doStep(t, h) are the values at t + h (Gauss-Seidel master); "
                  "false: at t (FMI semantics). Only Q_mean depends on it", False))
    inputs = {"Omega": "Angular velocity in the wing frame", "dOmega": "Time derivative of Omega",
              "V_inf": "Air velocity relative to the hinge in the wing frame (forward flight; 0: hover)",
              "q": "Modal response (two-way only)", "dq": "Modal velocity (two-way only)",
              "ddq": "Modal acceleration (two-way only)"}
    texts = {"Q_mean": "Mean of Q over the last communication step (its input samples' polynomial; "
                       "for a structure with Q_step_mean, docs/coupling.md)",
             "F_N": "Total aerodynamic normal force incl. added mass"}
    strips = True
    files: dict[str, str] = {}         # String parameter naming a file -> the resource read when it is empty

    @classmethod
    def coefficients(cls, values: dict) -> bet.AeroCoefficients:
        """The coefficients the strips use, from the FMU's parameter ``values``."""
        return bet_coefficients(values)

    def __init__(self, wing: WingModel, coef: bet.AeroCoefficients | None = None, n_strips: int = 20,
                 elements: bet.BladeElements | None = None):
        self.wing, self.coef = wing, coef if coef is not None else bet.AeroCoefficients()
        self.elements = elements if elements is not None else bet.blade_elements(wing, n_strips)
        self.n_strips = self.elements.n_strips

    @classmethod
    def from_parameters(cls, wing: WingModel, values: dict) -> BetModel:
        return cls(wing, cls.coefficients(values), int(values.get("n_strips", 20)))

    @classmethod
    def build(cls, wing: WingModel, values: dict, previous, resource, made) -> BetModel:
        """The model of the FMU's parameter ``values``: its coefficients anew, its strips those of
        ``previous`` if their number is unchanged, else made once per process (``made``)."""
        n = int(values["n_strips"])
        if n < 1:
            raise ValueError(f"n_strips = {n!r}: needs at least one strip")
        elements = (previous.elements if previous is not None and previous.n_strips == n
                    else made(("blade_elements", n), lambda: bet.blade_elements(wing, n)))
        return cls(wing, cls.coefficients(values), elements=elements)

    # --- the protocol ---------------------------------------------------------------------
    def loads(self, Omega, dOmega, V_inf=None, elastic=None, t=None) -> AeroLoads:
        strips = self.strip_loads(Omega, dOmega, elastic, V_inf)
        return AeroLoads(*self.modal_forces(strips), strips)

    def wing_loads(self, strips, Omega, V_inf=None, dq=None):
        return bet.wing_loads(self.elements, strips, Omega, V_inf, dq)

    # --- what the studies need beyond it ----------------------------------------------------
    def strip_loads(self, Omega, dOmega, elastic=None, V_inf=None, quadrant=None) -> bet.StripLoads:
        return bet.strip_loads(self.elements, self.coef, Omega, dOmega, elastic, V_inf, quadrant)

    def modal_forces(self, strips: bet.StripLoads):
        return bet.modal_forces(self.elements, strips)

    def elastic_motion(self, q, dq, ddq):
        return self.elements.elastic_motion(q, dq, ddq)

    def added_mass_matrix(self, strips: bet.StripLoads) -> np.ndarray:
        return self.elements.added_mass_matrix(self.coef, strips)

    def step_mean_forces(self, inputs, two_way: bool = False, now: float | None = None, instant: bool = False,
                         t: float = 0.0, h: float = 0.0):
        """The step's mean from the input samples' polynomial ``inputs(fractions)`` (docs/coupling.md)."""
        return bet.step_mean_forces(self.elements, self.coef, inputs, two_way, now=now, instant=instant)

    # Eq. 26's branches (its kinks in the angle of attack), for a solver that restarts at them
    angle_quadrant = staticmethod(bet.angle_quadrant)
    quadrant_margin = staticmethod(bet.quadrant_margin)
    quadrant_toward = staticmethod(bet.quadrant_toward)


class TableModel:
    """Loads replayed from a periodic table of one wingbeat (docs/tables.md, ``fmus.aero_table``):
    ``Q(t)`` and ``F_N(t)`` at the wingbeat fraction ``t f + phase``, whatever the motion (the
    table is a function of time). It has no strips: ``strips`` is None, and no wing loads."""

    name = "table"
    model_identifier = "TableLoad"
    parameters = ("table", "f", "phase")
    description = ("Aerodynamic modal forces from a periodic table of one wingbeat (CFD loads, "
                   "or a frozen BET run), projected on the wing's modes with Eq. 16")
    fmu_parameters = (
        Parameter("table", "String", "fixed", None, "Table file (CSV, docs/tables.md); empty: the table shipped in "
                  "the FMU", ""),
        Parameter("f", "Real", "tunable", "Hz", "Flap frequency: the table's wingbeat lasts 1/f", 25.0, 0.01, 1000.0,
                  "a flap frequency; insects flap at about 5 to 1000 Hz"),
        Parameter("phase", "Real", "tunable", "1", "Wingbeat fraction of the table at t = 0", 0.0, -1.0, 1.0,
                  "a fraction of one wingbeat"))
    inputs = {"Omega": "Angular velocity in the wing frame (not used)", "dOmega": "Time derivative of Omega (not used)"}
    texts = {"Q_mean": "Mean of Q over the last communication step (for a structure with Q_step_mean)",
             "F_N": "Total normal force of the table (0 if it has none)"}
    strips = False
    files = {"table": "table.csv"}
    frequency_parameter = "f"          # kept equal to the scenario's flap frequency (flapfsi.library)

    def __init__(self, table, f: float, phase: float = 0.0):
        if not (math.isfinite(f) and math.isfinite(phase)):
            raise ValueError(f"f = {f!r} Hz, phase = {phase!r}: not finite")
        if f <= 0:
            raise ValueError(f"f = {f!r} Hz: the flap frequency must be positive")
        self.table, self.f, self.phase = table, float(f), float(phase)

    def fractions(self, t):
        """The wingbeat fraction of the table at time(s) ``t``."""
        return np.asarray(t, dtype=float) * self.f + self.phase

    @classmethod
    def build(cls, wing: WingModel, values: dict, previous, resource, made) -> TableModel:
        """The table the FMU's ``table`` names (empty: the one it ships), read again only when
        that file is another."""
        from .aero_table import read_table
        path = values["table"] or str(resource("table.csv"))
        if not values["table"] and not resource("table.csv").exists():
            raise ValueError("table: no table file given, and none is shipped in this FMU")
        table = previous.table if previous is not None and previous.table.path == path else read_table(path, wing)
        return cls(table, values["f"], values["phase"])

    def step_mean_forces(self, inputs=None, two_way: bool = False, now: float | None = None, instant: bool = False,
                         t: float = 0.0, h: float = 0.0):
        """``(Q_mean, None, Q, F_N, strips)`` over the step ``t .. t + h``: the table's mean by
        two-point Gauss quadrature (a function of time alone), and its value at the step's end."""
        from .sampled import GAUSS_FRACTIONS, GAUSS_WEIGHTS
        end = self.loads(t=t + h)
        return GAUSS_WEIGHTS @ self.loads(t=t + h * GAUSS_FRACTIONS).Q, None, end.Q, end.F_N, lambda: None

    def loads(self, Omega=None, dOmega=None, V_inf=None, elastic=None, t=None) -> AeroLoads:
        """The table at ``t`` (a time or an array of times): Q (modes,) or (instants, modes)."""
        if t is None:
            raise ValueError("a table's loads are a function of time: give t")
        scalar = np.ndim(t) == 0
        Q, F_N = self.table.at(np.atleast_1d(self.fractions(t)))
        return AeroLoads(Q[0], float(F_N[0]), None) if scalar else AeroLoads(Q, F_N, None)

    def wing_loads(self, strips, Omega, V_inf=None, dq=None):
        raise ValueError("a table of modal forces gives no strip forces: no F_w, M_w or P_aero")
