"""The aerodynamic models flapfsi builds an FMU for, by name.

Registering a model is one line here; its FMU (built-in name = the model's name) is made by
fmus.build from the one aerodynamic slave (fmus/slaves/aero_load.py), which declares what the
model says and evaluates it. The studies evaluate the models of the motion (those with strips);
a table (``TableModel``) replays loads as a function of time.
"""
from __future__ import annotations

from .aero_example import DoubledLiftBet
from .aero_models import AeroModel, BetModel, TableModel
from .wing import WingModel

AERO_MODELS: dict[str, type] = {
    BetModel.name: BetModel,
    TableModel.name: TableModel,
    DoubledLiftBet.name: DoubledLiftBet,        # the example of docs/architecture.md
}


def aero_model(kind: str, wing: WingModel, values: dict) -> AeroModel | None:
    """The registered model ``kind`` set by an FMU's parameter ``values``, for the studies; None
    for a model that replays loads (no strips: its table is the FMU's, a function of time)."""
    try:
        model = AERO_MODELS[kind]
    except KeyError:
        raise ValueError(f"no aerodynamic model {kind!r}; registered: {', '.join(AERO_MODELS)}") from None
    return model.from_parameters(wing, values) if model.strips else None
