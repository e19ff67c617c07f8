"""A thin driver of the built FMU through fmpy's FMU2Slave (and Fmi3, FMU3Slave or
FMU3Model), for the FMU-level tests.

Independent of the quadfmu API on purpose: these tests check the FMU as any other
co-simulation tool sees it. Log messages are collected so a test can assert on them, and
``raw`` calls an fmi2 function through ctypes without fmpy's argument handling, to pass
NULL pointers and other things a careless caller might.
"""

from __future__ import annotations

import ctypes
import tempfile
from functools import lru_cache

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback

OK, WARNING, DISCARD, ERROR, FATAL = range(5)


@lru_cache(maxsize=4)
def unpacked(fmu_path: str):
    """(model description, unzip directory) of an FMU, extracted once per process."""
    md = read_model_description(fmu_path)
    return md, extract(fmu_path, unzipdir=tempfile.mkdtemp(prefix="quadfmu-test-"))


class Instance:
    """What both interfaces' drivers share: the instance with a log collector, and values
    by name. Subclasses say which fmpy class and which model identifier."""

    fmpy_class = FMU2Slave

    def __init__(self, fmu_path, *, instance_name="quad", logging_on=True):
        self.md, unzipdir = unpacked(str(fmu_path))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu = self.fmpy_class(
            guid=self.md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=self.model_identifier(),
            instanceName=instance_name,
        )
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.c = self.fmu.component
        self.time = 0.0

    def model_identifier(self) -> str:
        return self.md.coSimulation.modelIdentifier

    def _log(self, env, name, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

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

    def raw(self, fname, *args):
        """Calls an fmi2 function through ctypes and returns its status, never raising."""
        return self.fmu._functions[fname](*args)

    def errors(self):
        return [m for s, _, m in self.messages if s >= ERROR]


class Slave(Instance):
    """One co-simulation instance, instantiated; call ``initialize`` to reach step mode."""

    # ---- life cycle --------------------------------------------------------------------

    def initialize(self, start_time=0.0, stop_time=None, **values):
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set(**values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time
        return self

    # ---- values ------------------------------------------------------------------------

    def get(self, *names):
        values = self.fmu.getReal([self.vr(n) for n in names])
        return values if len(names) > 1 else values[0]

    def rpm(self, n1, n2, n3, n4):
        self.set(n1=n1, n2=n2, n3=n3, n4=n4)

    def step(self, h, t=None):
        """One doStep from the current time (or ``t``)."""
        t = self.time if t is None else t
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        self.time = t + h

    def run(self, stop_time, h, names, rpm_of_step=None):
        """Steps to stop_time with communication step h (time as k*h) and returns a
        dict of lists of ``names`` at every communication point. rpm_of_step(k) is set at
        t_k, before the step from t_k; the outputs read at t_k+1 (U1..U4 among them) are
        those of that step, as in fmpy's results."""
        n = round((stop_time - self.time) / h)
        t0 = self.time
        if rpm_of_step is not None:
            self.rpm(*rpm_of_step(0))
        rows = {name: [v] for name, v in zip(names, self.getn(names), strict=True)}
        for k in range(n):
            if rpm_of_step is not None:
                self.rpm(*rpm_of_step(k))
            self.step(h, t0 + k * h)
            for name, v in zip(names, self.getn(names), strict=True):
                rows[name].append(v)
        self.time = t0 + n * h
        return rows

    # ---- raw calls ---------------------------------------------------------------------

    def raw_initialize(self, **values):
        """Sets `values` in initialization mode and returns the status of
        fmi2ExitInitializationMode, never raising: the check a value only meets at the exit."""
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**values)
        self.fmu.enterInitializationMode()
        return self.raw("fmi2ExitInitializationMode", self.c)

    def raw_set_real(self, names, values):
        n = len(names)
        vrs = (ctypes.c_uint * n)(*[self.vr(k) for k in names])
        vals = (ctypes.c_double * n)(*values)
        return self.raw("fmi2SetReal", self.c, vrs, n, vals)

    def raw_get_real(self, names):
        n = len(names)
        vrs = (ctypes.c_uint * n)(*[self.vr(k) for k in names])
        vals = (ctypes.c_double * n)()
        status = self.raw("fmi2GetReal", self.c, vrs, n, vals)
        return status, list(vals)

    def raw_do_step(self, t, h):
        return self.raw("fmi2DoStep", self.c, ctypes.c_double(t), ctypes.c_double(h), 1)


def fmi2_slave(path, name, logs=None):
    """Any FMI 2.0 co-simulation FMU instantiated through fmpy, its log messages appended to
    `logs` if given; returns the slave and its value references by name (the controller,
    estimator and closed-loop tests share it)."""
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    def logger(env, instance, status, category, message):
        if logs is not None:
            logs.append(message.decode())

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=callbacks)
    fmu._keep = callbacks
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


class Fmi3:
    """One FMI 3.0 instance of any of the FMUs (its model identifier from its model
    description), values by name, log messages collected as (status, message).
    ``interface`` is "CoSimulation" or "ModelExchange"; `instantiate` goes to fmpy's
    instantiate (intermediateUpdate, earlyReturnAllowed, ...)."""

    def __init__(self, fmu_path, *, interface="CoSimulation", name="quad3", **instantiate):
        self.md, unzipdir = unpacked(str(fmu_path))
        self.vrs = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self._log = fmi3LogMessageCallback(
            lambda env, status, category, message: self.messages.append(
                (status, message.decode())))
        cls, kind = ((FMU3Slave, self.md.coSimulation) if interface == "CoSimulation"
                     else (FMU3Model, self.md.modelExchange))
        self.fmu = cls(guid=self.md.guid, unzipDirectory=unzipdir,
                       modelIdentifier=kind.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=False, logMessage=self._log, **instantiate)
        self.time = 0.0

    def set(self, **values):
        for name, value in values.items():
            if self.types[name] == "Int32":
                self.fmu.setInt32([self.vrs[name]], [int(value)])
            else:
                self.fmu.setFloat64([self.vrs[name]], [float(value)])

    def get(self, names):
        return self.fmu.getFloat64([self.vrs[n] for n in names])

    getn = get  # the name Slave gives it

    def initialize(self, **values):
        self.set(**values)
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()
        return self

    def vector(self, function):
        """An fmi3 function that fills an array of the continuous states' length."""
        nx = self.md.numberOfContinuousStates
        out = (ctypes.c_double * nx)()
        getattr(self.fmu, function)(self.fmu.component, out, nx)
        return list(out)

    def set_states(self, x):
        self.fmu.fmi3SetContinuousStates(self.fmu.component, (ctypes.c_double * len(x))(*x),
                                         len(x))

    def step(self, h, t=None):
        """A co-simulation step of h from t (default: where the last one ended); fmpy's
        (eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime)."""
        result = self.fmu.doStep(self.time if t is None else t, h)
        self.time = result[3]
        return result

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
