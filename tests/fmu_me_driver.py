"""A thin driver of the built FMU's Model Exchange interface through fmpy's FMU2Model.

The Model Exchange counterpart of fmu_driver.Slave: it collects log messages and can call
an fmi2 function raw, through ctypes, to pass what a careless importer might.
"""

from __future__ import annotations

import ctypes

from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Model,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmu_driver import ERROR, unpacked

# The core's own states, first in the state vector (fmu_src/quad_model.h); extensions of the
# model may append more.
NX = 13


class Model:
    """One Model Exchange instance, instantiated; ``initialize`` takes it to continuous-time
    mode, as fmpy's own Model Exchange loop does."""

    def __init__(self, fmu_path, *, instance_name="quad-me", logging_on=True):
        self.md, unzipdir = unpacked(str(fmu_path))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = FMU2Model(
            guid=self.md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=self.md.modelExchange.modelIdentifier,
            instanceName=instance_name,
        )
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.c = self.fmu.component
        self.nx = self.md.numberOfContinuousStates

    def _log(self, env, name, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def initialize(self, start_time=0.0, **values):
        self.fmu.setupExperiment(startTime=start_time)
        self.set(**values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.newDiscreteStates()
        self.fmu.enterContinuousTimeMode()
        return self

    def free(self):
        if self.fmu is not None:
            self.fmu.freeInstance()
            self.fmu = None

    def vr(self, name):
        return self.variables[name].valueReference

    def set(self, **values):
        reals = {k: v for k, v in values.items() if self.variables[k].type == "Real"}
        ints = {k: v for k, v in values.items() if self.variables[k].type == "Integer"}
        if reals:
            self.fmu.setReal([self.vr(k) for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vr(k) for k in ints], [int(v) for v in ints.values()])

    def getn(self, names):
        return self.fmu.getReal([self.vr(n) for n in names])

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

    # ---- raw calls ---------------------------------------------------------------------

    def raw(self, fname, *args):
        """Calls an fmi2 function through ctypes and returns its status, never raising."""
        return self.fmu._functions[fname](*args)

    def errors(self):
        return [m for s, _, m in self.messages if s >= ERROR]
