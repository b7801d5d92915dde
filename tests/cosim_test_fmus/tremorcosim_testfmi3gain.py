"""An FMI 3.0 test FMU (PythonFMU3): y = k*u computed on get (direct feedthrough), for the
master's FMI 3 path."""
from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64


class TestFmi3Gain(Fmi3Slave):
    description = "FMI 3.0 test gain y = k*u (tremor-cosim tests)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time, self.u, self.k = 0.0, 0.0, 1.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("u", causality=Fmi3Causality.input,
                                       variability=Fmi3Variability.continuous, start=0.0))
        self.register_variable(Float64("y", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous, initial="calculated",
                                       getter=lambda: self.k * self.u))
        self.register_variable(Float64("k", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, start=1.0))

    def do_step(self, current_time, step_size):
        return True
