"""The physics of a scenario as plain data: what the monolithic solution, harmonic balance and
Floquet analysis work on (no FMI; ``flapfsi.studies.reference.one_way_model`` reads it from a
scenario's FMU parameters)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flapfsi.fmus.bet import AeroCoefficients
from flapfsi.fmus.wing import WingModel


@dataclass
class OneWayModel:
    instances: dict[str, str]          # role -> instance name
    wing: WingModel
    kinematics: object                 # HarmonicKinematics, FourierKinematics or TableKinematics
    coef: AeroCoefficients
    n_strips: int
    f_n: np.ndarray
    zeta: np.ndarray
    q0: np.ndarray
    dq0: np.ndarray
    two_way: bool = False
    U: np.ndarray | None = None        # hinge velocity in XYZ (forward flight); None or 0: hover
