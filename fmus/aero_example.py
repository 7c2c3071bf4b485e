"""An example aerodynamic model: the BET with its maximum lift coefficient doubled.

It is how a model of the BET family is added (docs/architecture.md): this file (its physics),
one line in fmus/aero_registry.py (its registration), tests/test_aero_model.py (its test). Its
FMU is the built-in ``bet_doubled_lift``; ``flapfsi run``, ``reference``, ``accuracy``, ``report``, the
studies and ``ssp export`` take it as they take ``bet``.
"""
from __future__ import annotations

import dataclasses

from .aero_models import BetModel


class DoubledLiftBet(BetModel):
    """Eqs. 19-26 with C_L,max of Eq. 20 twice the parameter ``CLmax`` (a stronger leading-edge vortex,
    say); everything else is the BET's."""

    name = "bet_doubled_lift"
    model_identifier = "BetLoadDoubledLift"
    description = "Example model: the blade-element aerodynamics with CLmax doubled (Eq. 20)"

    @classmethod
    def coefficients(cls, values: dict):
        coef = super().coefficients(values)
        return dataclasses.replace(coef, CLmax=2.0 * coef.CLmax)
