"""One driver over fmpy for any of the five FMUs, FMI 2.0 or 3.0, co-simulation or Model
Exchange, whose calls answer whether the FMU returned OK instead of raising: the tests of
tests/fmu/test_fmu_promises.py ask every FMU the same questions and look at the status and the
values together (an OK with a value that is not finite is what they catch).
"""

from __future__ import annotations

import ctypes
import math
from functools import lru_cache

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback

ERROR = 3


@lru_cache(maxsize=16)
def unpacked(path: str):
    md = read_model_description(path)
    return md, extract(path)


class Fmu:
    """One instance, instantiated. ``interface`` is "CoSimulation" or "ModelExchange"."""

    def __init__(self, path, interface="CoSimulation", name="probe"):
        self.md, unzipdir = unpacked(str(path))
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.me = interface == "ModelExchange"
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []
        desc = self.md.modelExchange if self.me else self.md.coSimulation
        if self.fmi3:
            cls = FMU3Model if self.me else FMU3Slave
            self._log = fmi3LogMessageCallback(
                lambda env, status, category, message: self.messages.append(message.decode()))
        else:
            cls = FMU2Model if self.me else FMU2Slave
            self._log = fmi2CallbackLoggerTYPE(
                lambda env, nm, status, category, message: self.messages.append(message.decode()))
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = self._log
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = cls(guid=self.md.guid, unzipDirectory=unzipdir,
                       modelIdentifier=desc.modelIdentifier, instanceName=name)
        if self.fmi3:
            self.fmu.instantiate(loggingOn=False, logMessage=self._log)
        else:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=False)
        self.nx = self.md.numberOfContinuousStates
        self.time = 0.0
        self.initialising = False

    def free(self):
        self.fmu.freeInstance()

    @staticmethod
    def _ok(function, *args):
        try:
            return True, function(*args)
        except Exception as error:  # fmpy raises on any status above warning
            if "status" not in str(error):
                raise
            return False, None

    def last_error(self) -> str:
        return self.messages[-1] if self.messages else ""

    # ---- values --------------------------------------------------------------------------

    def vr(self, name):
        return self.variables[name].valueReference

    def set(self, **values) -> bool:
        """Sets each value; False at the first refusal."""
        for name, value in values.items():
            integer = self.variables[name].type in ("Integer", "Int32")
            if self.fmi3:
                f = self.fmu.setInt32 if integer else self.fmu.setFloat64
            else:
                f = self.fmu.setInteger if integer else self.fmu.setReal
            if not self._ok(f, [self.vr(name)], [int(value) if integer else float(value)])[0]:
                return False
        return True

    def get(self, names) -> tuple[bool, list[float] | None]:
        f = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        return self._ok(f, [self.vr(n) for n in names])

    def reals(self, causalities=("output",)):
        return [v.name for v in self.md.modelVariables
                if v.causality in causalities and v.type in ("Real", "Float64")]

    # ---- life cycle ----------------------------------------------------------------------

    def enter_initialization(self, **values) -> bool:
        if not self.fmi3:
            self.fmu.setupExperiment(startTime=0.0)
        if not self.set(**values):
            return False
        self.fmu.enterInitializationMode()
        self.initialising = True
        return True

    def exit_initialization(self) -> bool:
        ok = self._ok(self.fmu.exitInitializationMode)[0]
        self.initialising = False
        if ok and self.me:
            if self.fmi3:
                self.fmu.updateDiscreteStates()
            else:
                self.fmu.newDiscreteStates()
            self.fmu.enterContinuousTimeMode()
        return ok

    def initialize(self, **values) -> bool:
        return self.enter_initialization(**values) and self.exit_initialization()

    def step(self, h) -> bool:
        ok, result = self._ok(self.fmu.doStep, self.time, h)
        if ok:
            self.time = result[3] if self.fmi3 else self.time + h
        return ok

    # ---- FMU states ----------------------------------------------------------------------

    def get_state(self):
        return self.fmu.getFMUState() if self.fmi3 else self.fmu.getFMUstate()

    def set_state(self, state) -> bool:
        return self._ok(self.fmu.setFMUState if self.fmi3 else self.fmu.setFMUstate, state)[0]

    def serialize(self, state) -> bytes:
        f = self.fmu.serializeFMUState if self.fmi3 else self.fmu.serializeFMUstate
        return bytes(f(state))

    def deserialize(self, data: bytes):
        """(True, state) or (False, None)."""
        f = self.fmu.deserializeFMUState if self.fmi3 else self.fmu.deSerializeFMUstate
        return self._ok(f, data)

    # ---- Model Exchange ------------------------------------------------------------------

    def _vector(self, fmi2_name, fmi3_name, values=None):
        array = (ctypes.c_double * self.nx)(*(values or []))
        f = getattr(self.fmu, fmi3_name if self.fmi3 else fmi2_name)
        ok, _ = self._ok(f, self.fmu.component, array, self.nx)
        return ok, list(array)

    def derivatives(self):
        return self._vector("fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives")

    def states(self):
        return self._vector("fmi2GetContinuousStates", "fmi3GetContinuousStates")[1]

    def set_states(self, x) -> bool:
        return self._vector("fmi2SetContinuousStates", "fmi3SetContinuousStates", x)[0]


def all_finite(values) -> bool:
    return all(math.isfinite(v) for v in values)
