"""The BET load FMU with its spanwise load as outputs (paper Fig. 8): per strip the normal force
``dF_N`` (Eq. 24, the circulatory part; added mass excluded, as in the paper's figure), the centre
of pressure ``x_cp`` (Eq. 26) and the strip's span position ``r``, and the spanwise force centre
``r_F = sum r_i |dF_N,i| / sum |dF_N,i|``. FMI 2 fixes the number of outputs when the FMU is built,
so this variant has ``STRIPS`` strips exactly; the plain BET FMU stays lean."""
from __future__ import annotations

import numpy as np

from ..aero_models import spanwise_force_centre
from ..aero_registry import AERO_MODELS
from ._base import require
from .aero_load import AeroLoad

STRIPS = 20


class BetLoadSpanwise(AeroLoad):
    MODEL = "bet"
    description = AERO_MODELS["bet"].description + f"; with the spanwise load of its {STRIPS} strips (dF_N, x_cp, r, r_F)"
    FEEDTHROUGH = AeroLoad.feedthrough(AERO_MODELS["bet"]) | dict.fromkeys(
        ("dF_N", "x_cp", "r_F"), tuple(AERO_MODELS["bet"].inputs))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.vector("dF_N", "output", "continuous", "N", "Normal force of the strip, Eq. 24 (no added mass)",
                    start=np.zeros(STRIPS))
        self.vector("x_cp", "output", "continuous", "m", "Centre of pressure of the strip, Eq. 26", start=np.zeros(STRIPS))
        self.vector("r", "output", "continuous", "m", "Span position of the strip's centre", start=np.zeros(STRIPS))
        self.real("r_F", "output", "continuous", "m", "Spanwise force centre: sum r |dF_N| / sum |dF_N| "
                  "(held where no strip carries a normal force)", start=0.0)

    def _spanwise(self) -> None:
        model = self._aero()
        el = model.elements
        elastic = model.elastic_motion(self.q, self.dq, self.ddq) if self.two_way else None
        with np.errstate(all="ignore"):
            loads = model.strip_loads(self.Omega, self.dOmega, elastic, self.V_inf)
        self.dF_N[:], self.x_cp[:], self.r[:] = loads.dF_N, loads.x_cp, el.r
        r_F = spanwise_force_centre(el.r, loads.dF_N)
        if r_F is not None:
            self.r_F = r_F
        elif self.r_F == 0.0:
            self.r_F = float(el.r.mean())      # at rest from the start: mid-span until a force acts

    def initialize(self) -> None:
        require(self.n_strips == STRIPS, f"n_strips = {self.n_strips!r}: this FMU outputs the spanwise load of "
                f"exactly {STRIPS} strips (FMI fixes the outputs when it is built); use the plain BET FMU for another count")
        super().initialize()
        self._spanwise()

    def _evaluate(self, t: float | None = None) -> None:
        super()._evaluate(t)
        if getattr(self, "dF_N", None) is not None and self.initialized:
            self._spanwise()

    def advance(self, t: float, h: float) -> None:
        super().advance(t, h)
        self._spanwise()
