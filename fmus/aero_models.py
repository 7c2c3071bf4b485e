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


class AeroLoads(NamedTuple):
    """One evaluation: ``Q`` (modes,) or (instants, modes), the total normal force ``F_N``, and the
    per-strip loads they were worked out from."""

    Q: np.ndarray
    F_N: float | np.ndarray
    strips: bet.StripLoads


class AeroModel(Protocol):
    """What every aerodynamic model gives (the blade-element theory is the first)."""

    name: str
    parameters: tuple[str, ...]        # the FMU parameters that set it (names as the FMU declares them)

    def loads(self, Omega, dOmega, V_inf=None, elastic=None) -> AeroLoads: ...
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
    fmus/slaves/bet_load.py) and what it changes, registered in fmus/aero_registry.py."""

    name = "bet"
    model_identifier = "BetLoad"       # its FMU's model name (the slave class)
    parameters = ("n_strips", "rho", "CLmax", "CDmax", "CD0")
    description = ("Quasi-steady blade-element aerodynamics with added mass; modal forces Q_k (Eq. 16); "
                   "optionally two-way (the wing's elastic motion acts on the air)")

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

    # --- the protocol ---------------------------------------------------------------------
    def loads(self, Omega, dOmega, V_inf=None, elastic=None) -> AeroLoads:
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

    def step_mean_forces(self, inputs, two_way: bool = False, now: float | None = None, instant: bool = False):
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

    def __init__(self, table, f: float, phase: float = 0.0):
        if not (math.isfinite(f) and math.isfinite(phase)):
            raise ValueError(f"f = {f!r} Hz, phase = {phase!r}: not finite")
        if f <= 0:
            raise ValueError(f"f = {f!r} Hz: the flap frequency must be positive")
        self.table, self.f, self.phase = table, float(f), float(phase)

    def fractions(self, t):
        """The wingbeat fraction of the table at time(s) ``t``."""
        return np.asarray(t, dtype=float) * self.f + self.phase

    def loads(self, Omega=None, dOmega=None, V_inf=None, elastic=None, t=None) -> AeroLoads:
        """The table at ``t`` (a time or an array of times): Q (modes,) or (instants, modes)."""
        if t is None:
            raise ValueError("a table's loads are a function of time: give t")
        scalar = np.ndim(t) == 0
        Q, F_N = self.table.at(np.atleast_1d(self.fractions(t)))
        return AeroLoads(Q[0], float(F_N[0]), None) if scalar else AeroLoads(Q, F_N, None)

    def wing_loads(self, strips, Omega, V_inf=None, dq=None):
        raise ValueError("a table of modal forces gives no strip forces: no F_w, M_w or P_aero")
