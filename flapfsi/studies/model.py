"""The model of a scenario's system as plain data: what every study (the direct solution, the
monolithic reference, harmonic balance and Floquet, tables, UVLM) and the physical results work
on, with no FMI. ``flapfsi.system.system_model`` builds it from a scenario, once."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from flapfsi.flight import Flight
from flapfsi.fmus.aero_models import AeroModel
from flapfsi.fmus.wing import WingModel


@dataclass(frozen=True)
class Structure:
    """The modal structure of Eq. 18: natural frequencies, damping ratios, initial state."""

    f_n: np.ndarray
    zeta: np.ndarray
    q0: np.ndarray
    dq0: np.ndarray


@dataclass(frozen=True)
class SystemModel:
    """A scenario's system (``system_model``); ``roles``: role -> instance, for those it has."""

    roles: dict[str, str]
    wing: WingModel | None
    kinematics: object | None          # HarmonicKinematics, FourierKinematics or TableKinematics
    aero: AeroModel | None             # None: no aerodynamic instance, or one without a model (a table)
    structure: Structure | None
    flight: Flight
    time: object                       # the run's TimeGrid (orchestrator.scenario)
    two_way: bool = False
    U: np.ndarray = field(default_factory=lambda: np.zeros(3))   # the hinge's velocity in XYZ (forward flight)

    # the names the studies read (kept short: m.f_n, m.zeta, m.q0, m.dq0)
    f_n = property(lambda self: self.structure.f_n)
    zeta = property(lambda self: self.structure.zeta)
    q0 = property(lambda self: self.structure.q0)
    dq0 = property(lambda self: self.structure.dq0)

    @property
    def instances(self) -> dict[str, str]:
        return self.roles

    def with_structure(self, **changes) -> SystemModel:
        return dataclasses.replace(self, structure=dataclasses.replace(self.structure, **changes))
