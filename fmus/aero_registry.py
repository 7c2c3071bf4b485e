"""The aerodynamic models flapfsi builds an FMU for and its studies evaluate, by name.

Registering a model is one line here; its FMU (built-in name = the model's name) is made by
fmus.build from the slave that serves its family (the BET's: fmus/slaves/bet_load.py). The table
model (``TableModel``, the table FMU's) is an implementation of the same protocol, served by its
own slave (fmus/slaves/table_load.py): it is made from a table file, not only from parameters.
"""
from __future__ import annotations

from .aero_example import DoubledLiftBet
from .aero_models import AeroModel, BetModel
from .wing import WingModel

AERO_MODELS: dict[str, type] = {
    BetModel.name: BetModel,
    DoubledLiftBet.name: DoubledLiftBet,        # the example of docs/architecture.md
}


def aero_model(kind: str, wing: WingModel, values: dict) -> AeroModel:
    """The registered model ``kind`` set by an FMU's parameter ``values``."""
    try:
        model = AERO_MODELS[kind]
    except KeyError:
        raise ValueError(f"no aerodynamic model {kind!r}; registered: {', '.join(AERO_MODELS)}") from None
    return model.from_parameters(wing, values)
