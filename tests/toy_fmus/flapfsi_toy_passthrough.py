"""Toy FMU passing on what it is given, of every FMI type but Real: each output is its input as
set (a direct feedthrough), ``text_out`` with the String parameter ``prefix`` before it. The test
makes ``mode_in``/``mode_out`` Enumerations in the model description (pythonfmu has none: an
Enumeration is read and set as an Integer)."""
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, String


class ToyPassthrough(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.prefix = ""
        self.count_in, self.flag_in, self.text_in, self.mode_in = 0, False, "", 1
        self.register_variable(String("prefix", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable,
                                      initial=Fmi2Initial.exact))
        for kind, name in ((Integer, "count"), (Boolean, "flag"), (String, "text"), (Integer, "mode")):
            self.register_variable(kind(f"{name}_in", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Integer("count_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.calculated, getter=lambda: self.count_in))
        self.register_variable(Boolean("flag_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.calculated, getter=lambda: self.flag_in))
        self.register_variable(String("text_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                      initial=Fmi2Initial.calculated, getter=lambda: self.prefix + self.text_in))
        self.register_variable(Integer("mode_out", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.calculated, getter=lambda: self.mode_in))

    def do_step(self, current_time, step_size):
        return True
