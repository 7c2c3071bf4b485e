"""Toy FMU that ends the simulation: an Integer ``count`` up by ``increment`` each step; when it
reaches ``limit`` the step logs in category terminateSimulation (the flapfsi launcher turns this
into fmi2Discard with fmi2Terminated, FMI 2's way to end). ``odd`` is a Boolean output."""
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer


class ToyCounter(Fmi2Slave):
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.25)   # binary-exact steps

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.limit = 37
        self.increment = 1
        self.count = 0
        self.fail_at = -1          # the count at which a step fails without ending the simulation
        self.end_inside = False    # end inside the step that reaches the limit (it is not done)
        self.register_variable(Integer("limit", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                       initial=Fmi2Initial.exact))
        self.register_variable(Integer("increment", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.tunable, initial=Fmi2Initial.exact))
        self.register_variable(Integer("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                       initial=Fmi2Initial.exact))
        self.register_variable(Boolean("end_inside", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.calculated, getter=lambda: self.count % 2 == 1))

    def do_step(self, current_time, step_size):
        if self.count == self.fail_at:
            return False
        if self.end_inside and self.count + self.increment >= self.limit:
            self.log(f"count {self.count} would reach limit {self.limit}", category="terminateSimulation")
            return False
        self.count += self.increment
        if self.count >= self.limit:
            self.log(f"count {self.count} reached limit {self.limit}", category="terminateSimulation")
        return True
