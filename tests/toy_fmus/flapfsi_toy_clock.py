"""Toy FMU for the orchestrator tests: y = gain * (t, 2 t); fails from t >= fail_at on."""
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Real


class ToyClock(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain = 1.0
        self.fail_at = 1e30
        self.y = [0.0, 0.0]
        for name in ("gain", "fail_at"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable, initial=Fmi2Initial.exact))
        for i in range(2):
            self.register_variable(Real(f"y[{i + 1}]", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous, initial=Fmi2Initial.exact,
                                        getter=lambda i=i: self.y[i]))

    def do_step(self, current_time, step_size):
        t = current_time + step_size
        if t >= self.fail_at:
            self.log(f"clock: refusing t = {t:.6g} s (fail_at = {self.fail_at:g})", Fmi2Status.error)
            return False
        self.y = [self.gain * t, 2 * self.gain * t]
        return True
