"""Toy FMU: the force of a fluid's added mass on two bodies, F = -Ma a (Ma symmetric)."""
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Real


class ToyAddedMass(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ma11, self.ma12, self.ma22 = 1.3, 0.1, 1.2
        self.a1 = self.a2 = 0.0
        self.F1 = self.F2 = 0.0
        for name in ("ma11", "ma12", "ma22"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact))
        for name in ("a1", "a2"):
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in ("F1", "F2"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact))

    def _force(self):
        self.F1 = -(self.ma11 * self.a1 + self.ma12 * self.a2)
        self.F2 = -(self.ma12 * self.a1 + self.ma22 * self.a2)

    def exit_initialization_mode(self):
        self._force()

    def do_step(self, current_time, step_size):
        self._force()
        return True
