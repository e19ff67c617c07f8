"""A thin driver of the built FMU's Model Exchange interface through fmpy's FMU2Model.

The Model Exchange counterpart of fmu_driver.Slave: it collects log messages and can call
an fmi2 function raw, through ctypes, to pass what a careless importer might.
"""

from __future__ import annotations

import ctypes

from fmpy.fmi2 import FMU2Model
from fmu_driver import Instance

# The core's own states, first in the state vector (fmu_src/core/quad_model.h); extensions of the
# model may append more.
NX = 13


class Model(Instance):
    """One Model Exchange instance, instantiated; ``initialize`` takes it to continuous-time
    mode, as fmpy's own Model Exchange loop does."""

    fmpy_class = FMU2Model

    def __init__(self, fmu_path, *, instance_name="quad-me", logging_on=True):
        super().__init__(fmu_path, instance_name=instance_name, logging_on=logging_on)
        self.nx = self.md.numberOfContinuousStates

    def model_identifier(self) -> str:
        return self.md.modelExchange.modelIdentifier

    def initialize(self, start_time=0.0, **values):
        self.fmu.setupExperiment(startTime=start_time)
        self.set(**values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.newDiscreteStates()
        self.fmu.enterContinuousTimeMode()
        return self

    # ---- the continuous states, as lists -----------------------------------------------

    def states(self):
        x = (ctypes.c_double * self.nx)()
        self.fmu.getContinuousStates(x, self.nx)
        return list(x)

    def set_states(self, values):
        self.fmu.setContinuousStates((ctypes.c_double * self.nx)(*values), self.nx)

    def derivatives(self):
        dx = (ctypes.c_double * self.nx)()
        self.fmu.getDerivatives(dx, self.nx)
        return list(dx)
