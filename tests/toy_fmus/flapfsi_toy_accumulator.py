"""Toy FMU for the orchestrator tests: x[k+1] = x[k] + h * u, inputs taken as they are set."""
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Real


class ToyAccumulator(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = [0.0, 0.0]
        self.x = [0.0, 0.0]
        for i in range(2):
            self.register_variable(Real(f"u[{i + 1}]", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous,
                                        getter=lambda i=i: self.u[i],
                                        setter=lambda v, i=i: self.u.__setitem__(i, v)))
        for i in range(2):
            self.register_variable(Real(f"x[{i + 1}]", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact,
                                        getter=lambda i=i: self.x[i],
                                        setter=lambda v, i=i: self.x.__setitem__(i, v)))

    def do_step(self, current_time, step_size):
        self.x = [x + step_size * u for x, u in zip(self.x, self.u)]
        return True
