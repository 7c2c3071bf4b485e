"""Toy FMU for the master's start values: x' = k x stepped exactly, x(t + h) = x(t) e^(k h).
``x`` is a state output whose start value a master may set (initial="exact"); ``rate`` = k x
is calculated, so it may not be set; ``label`` is a String that names no file."""
import math

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Real, String


class ToyDecay(Fmi2Slave):
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.5, step_size=0.125)   # binary-exact steps

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = -1.0
        self.x = 1.0
        self.label = ""
        self.register_variable(String("label", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                      initial=Fmi2Initial.exact))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("x", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact))
        self.register_variable(Real("rate", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.calculated, getter=lambda: self.k * self.x))

    def do_step(self, current_time, step_size):
        self.x *= math.exp(self.k * step_size)
        return True
