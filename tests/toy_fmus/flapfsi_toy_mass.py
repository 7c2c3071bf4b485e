"""Toy FMU: two masses on springs, M a + K x = F, Newmark (average acceleration) with the force
given at the end of the step (a Gauss-Seidel partner): second order, unconditionally stable.
It starts at x = 0 with velocities v1_0, v2_0."""
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Real

PARAMS = ("m1", "m2", "k1", "k2", "v1_0", "v2_0")


class ToyMass(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m1, self.m2, self.k1, self.k2, self.v1_0, self.v2_0 = 1.0, 1.0, 1.0, 2.0, 1.0, 0.0
        self.F1 = self.F2 = 0.0
        self.x1 = self.x2 = self.v1 = self.v2 = self.a1 = self.a2 = 0.0
        for name in PARAMS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact))
        for name in ("F1", "F2"):
            self.register_variable(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in ("x1", "x2", "v1", "v2", "a1", "a2"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        # from rest at x = 0 with a velocity: the initial acceleration is 0 whatever the fluid
        self.v1, self.v2 = self.v1_0, self.v2_0
        self.a1 = (self.F1 - self.k1 * self.x1) / self.m1
        self.a2 = (self.F2 - self.k2 * self.x2) / self.m2

    def do_step(self, current_time, step_size):
        h = step_size
        for i, F in ((1, self.F1), (2, self.F2)):
            m, k = getattr(self, f"m{i}"), getattr(self, f"k{i}")
            x, v, a = getattr(self, f"x{i}"), getattr(self, f"v{i}"), getattr(self, f"a{i}")
            a_new = (F - k * (x + h * v + h * h / 4 * a)) / (m + k * h * h / 4)
            setattr(self, f"x{i}", x + h * v + h * h / 4 * (a + a_new))
            setattr(self, f"v{i}", v + h / 2 * (a + a_new))
            setattr(self, f"a{i}", a_new)
        return True
