"""FMI 3.0 test slave that fails on purpose, to test error reporting and cleanup.

A step that starts at or after ``fail_time`` raises (pythonfmu3 answers fmi3Fatal), after
``error_time`` it returns fmi3Error, after ``refuse_time`` False (fmi3Discard), and after
``stop_time`` it succeeds but asks to terminate (terminateSimulation). Each logs why first.
"""
from pythonfmu3 import (Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Status, Fmi3StepResult, Fmi3Variability,
                        Float64)


class MasterTest3Faulty(Fmi3Slave):
    """Fails on purpose."""

    dependencies = {"y": ()}  # see master3_test_source.py

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.fail_time = 1e300
        self.error_time = 1e300
        self.refuse_time = 1e300
        self.stop_time = 1e300
        self.y = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        for name in ("fail_time", "error_time", "refuse_time", "stop_time"):
            self.register_variable(Float64(name, causality=Fmi3Causality.parameter,
                                           variability=Fmi3Variability.fixed))
        self.register_variable(Float64("y", causality=Fmi3Causality.output, initial=Fmi3Initial.calculated))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time:
            raise RuntimeError(f"deliberate failure at t={current_time}")
        if current_time >= self.error_time:
            self.log(f"deliberate error at t={current_time}", Fmi3Status.error)
            return Fmi3StepResult(status=Fmi3Status.error)
        if current_time >= self.refuse_time:
            self.log(f"refusing the step at t={current_time}", Fmi3Status.discard)
            return False
        self.time = current_time + step_size
        self.y = self.time
        if current_time >= self.stop_time:
            self.log(f"asking to terminate at t={current_time}", Fmi3Status.warning)
            return Fmi3StepResult(terminateSimulation=True)
        return True

    def _get_fmu_state(self):
        return {"time": self.time, "y": self.y}

    def _set_fmu_state(self, state):
        self.time, self.y = state["time"], state["y"]
