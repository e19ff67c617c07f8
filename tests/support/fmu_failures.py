"""Makes each fmi2 call fail that can, one case each, and prints what happened as JSON lines.

    python tests/support/fmu_failures.py FMU [CASE ...]

Run in a subprocess by tests/fmu/test_fmu_failures.py (a crash fails the cases instead of the
test run). Covers the failure paths that tests/support/fmu_probe.py (bad values, co-simulation) and
the fuzzer (call order) do not name one by one: allocation failures, NULL pointers, foreign
FMU states, the Model Exchange argument checks.
"""

from __future__ import annotations

import ctypes
import json
import math
import sys

from fmpy import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmu2_fuzz import load_functions
from fmu_driver import Slave
from fmu_me_driver import Model

CS, ME = 1, 0  # fmi2CoSimulation, fmi2ModelExchange


class Failing:
    """Callbacks whose allocator refuses after `allow` allocations, and a log."""

    def __init__(self, allow):
        self.allow, self.messages = allow, []
        self.cb = fmi2CallbackFunctions()
        self.cb.logger = self._logger = fmi2CallbackLoggerTYPE(self._log)
        self.cb.allocateMemory = self._alloc = fmi2CallbackAllocateMemoryTYPE(self._calloc)
        self.cb.freeMemory = self._free = fmi2CallbackFreeMemoryTYPE(free)

    def _log(self, env, name, status, category, message):
        self.messages.append(message.decode())

    def _calloc(self, n, size):
        if self.allow <= 0:
            return None
        self.allow -= 1
        return calloc(n, size)


def instantiate(f, guid, fmu_type, callbacks, name=b"quad"):
    inst = f["fmi2Instantiate"]
    inst.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                     ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    inst.restype = ctypes.c_void_p
    return inst(name, fmu_type, guid.encode(), b"", callbacks and ctypes.addressof(callbacks),
                0, 1)


def cs(fmu, initialized=True):
    s = Slave(fmu)
    return s.initialize() if initialized else s


def me(fmu, mode="continuous"):
    m = Model(fmu)
    if mode == "continuous":
        m.initialize()
    return m


# Each case: (make the subject, make the call) -> the status; messages come from the subject.
def case_instantiate_without_callbacks(fmu, f):
    s = cs(fmu, initialized=False)
    return instantiate(f, s.md.guid, CS, None) is None, []


def case_instantiate_with_empty_name(fmu, f):
    log = Failing(10)
    s = cs(fmu, initialized=False)
    return instantiate(f, s.md.guid, CS, log.cb, name=b"") is None, log.messages


def case_instantiate_with_unknown_type(fmu, f):
    log = Failing(10)
    s = cs(fmu, initialized=False)
    return instantiate(f, s.md.guid, 7, log.cb) is None, log.messages


def case_instantiate_out_of_memory(fmu, f):
    log = Failing(0)
    s = cs(fmu, initialized=False)
    return instantiate(f, s.md.guid, CS, log.cb) is None, log.messages


def case_instantiate_out_of_memory_for_the_name(fmu, f):
    log = Failing(1)
    s = cs(fmu, initialized=False)
    return instantiate(f, s.md.guid, CS, log.cb) is None, log.messages


def with_failing_allocator(fmu, f, call):
    log = Failing(2)  # the instance and its name, then nothing
    s = cs(fmu, initialized=False)
    c = instantiate(f, s.md.guid, CS, log.cb)
    status = call(c) == 3  # fmi2Error
    f["fmi2FreeInstance"].argtypes = [ctypes.c_void_p]
    f["fmi2FreeInstance"](c)
    return status, log.messages


def case_get_fmu_state_out_of_memory(fmu, f):
    state = ctypes.c_void_p()
    return with_failing_allocator(fmu, f, lambda c: f["fmi2GetFMUstate"](c, ctypes.byref(state)))


def case_deserialize_out_of_memory(fmu, f):
    s = cs(fmu)
    blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    data = (ctypes.c_char * len(blob)).from_buffer_copy(bytes(blob))
    out = ctypes.c_void_p()
    return with_failing_allocator(
        fmu, f, lambda c: f["fmi2DeSerializeFMUstate"](c, data, len(blob), ctypes.byref(out)))


def call_on(subject, f, fn, *args):
    return f[fn](subject.c, *args), subject


def case_set_debug_logging_null_categories(fmu, f):
    return call_on(cs(fmu), f, "fmi2SetDebugLogging", 1, 2, None)


def case_set_debug_logging_null_category(fmu, f):
    return call_on(cs(fmu), f, "fmi2SetDebugLogging", 1, 1, (ctypes.c_char_p * 1)(None))


def case_setup_experiment_nan_start(fmu, f):
    return call_on(cs(fmu, False), f, "fmi2SetupExperiment", 0, 0.0, math.nan, 0, 0.0)


def case_setup_experiment_stop_before_start(fmu, f):
    return call_on(cs(fmu, False), f, "fmi2SetupExperiment", 0, 0.0, 2.0, 1, 1.0)


def case_enter_initialization_twice(fmu, f):
    s = cs(fmu, False)
    s.fmu.enterInitializationMode()
    return call_on(s, f, "fmi2EnterInitializationMode")


def case_exit_initialization_non_finite_state(fmu, f):
    s = cs(fmu, False)
    # Each value is finite, but v_B = R^T xi_dot adds two of them: inf.
    s.set(Xdot=1.7e308, Ydot=1.7e308, psi=0.7)
    s.fmu.enterInitializationMode()
    return call_on(s, f, "fmi2ExitInitializationMode")


def case_get_real_before_initialization(fmu, f):
    return call_on(cs(fmu, False), f, "fmi2GetReal", (ctypes.c_uint * 1)(10), 1,
                   (ctypes.c_double * 1)())


def case_get_integer_unknown_vr(fmu, f):
    return call_on(cs(fmu), f, "fmi2GetInteger", (ctypes.c_uint * 1)(4242), 1,
                   (ctypes.c_int * 1)())


def case_set_integer_unknown_vr(fmu, f):
    return call_on(cs(fmu, False), f, "fmi2SetInteger", (ctypes.c_uint * 1)(4242), 1,
                   (ctypes.c_int * 1)(1))


def case_set_integer_parameter_after_init(fmu, f):
    s = cs(fmu)
    return call_on(s, f, "fmi2SetInteger", (ctypes.c_uint * 1)(s.vr("formulation")), 1,
                   (ctypes.c_int * 1)(2))


def case_set_real_local_state(fmu, f):
    s = cs(fmu, False)
    return call_on(s, f, "fmi2SetReal", (ctypes.c_uint * 1)(s.vr("state.X")), 1,
                   (ctypes.c_double * 1)(1.0))


def case_set_real_after_terminate(fmu, f):
    s = cs(fmu)
    s.fmu.terminate()
    return call_on(s, f, "fmi2SetReal", (ctypes.c_uint * 1)(s.vr("n1")), 1,
                   (ctypes.c_double * 1)(3760.0))


def boolean_or_string(fn):
    """fmi2Get/SetBoolean and String: the FMU has no such variables, any vr is unknown."""
    def case(fmu, f):
        values = (ctypes.c_int * 1)() if "Boolean" in fn else (ctypes.c_char_p * 1)(b"x")
        return call_on(cs(fmu), f, fn, (ctypes.c_uint * 1)(1), 1, values)
    return case


def case_set_fmu_state_null(fmu, f):
    return call_on(cs(fmu), f, "fmi2SetFMUstate", None)


def case_set_fmu_state_not_a_state(fmu, f):
    junk = (ctypes.c_char * 4096)(*([0x7F] * 4096))
    return call_on(cs(fmu), f, "fmi2SetFMUstate", ctypes.addressof(junk))


def case_set_fmu_state_of_the_other_interface(fmu, f):
    m = me(fmu)
    state = m.fmu.getFMUstate()
    return call_on(cs(fmu), f, "fmi2SetFMUstate", state)


def case_free_fmu_state_null(fmu, f):
    return call_on(cs(fmu), f, "fmi2FreeFMUstate", None)


def case_serialized_size_null(fmu, f):
    s = cs(fmu)
    return call_on(s, f, "fmi2SerializedFMUstateSize", s.fmu.getFMUstate(), None)


def case_serialize_wrong_size(fmu, f):
    s = cs(fmu)
    buffer = (ctypes.c_char * 16)()
    return call_on(s, f, "fmi2SerializeFMUstate", s.fmu.getFMUstate(), buffer, 16)


def case_serialize_null_buffer(fmu, f):
    s = cs(fmu)
    return call_on(s, f, "fmi2SerializeFMUstate", s.fmu.getFMUstate(), None, 16)


def case_deserialize_null(fmu, f):
    return call_on(cs(fmu), f, "fmi2DeSerializeFMUstate", None, 10, None)


def case_do_step_past_stop_time(fmu, f):
    s = Slave(fmu).initialize(stop_time=0.5)
    return call_on(s, f, "fmi2DoStep", 0.0, 1.0, 1)


def case_do_step_nan_time(fmu, f):
    return call_on(cs(fmu), f, "fmi2DoStep", math.nan, 0.01, 1)


def case_do_step_on_model_exchange(fmu, f):
    return call_on(me(fmu), f, "fmi2DoStep", 0.0, 0.01, 1)


def case_cancel_step(fmu, f):
    return call_on(cs(fmu), f, "fmi2CancelStep")


def case_set_real_input_derivatives(fmu, f):
    return call_on(cs(fmu), f, "fmi2SetRealInputDerivatives", None, 0, None, None)


def case_get_real_output_derivatives(fmu, f):
    return call_on(cs(fmu), f, "fmi2GetRealOutputDerivatives", None, 0, None, None)


def case_get_status_null(fmu, f):
    return call_on(cs(fmu), f, "fmi2GetStatus", 0, None)


def case_get_real_status_wrong_kind(fmu, f):
    value = ctypes.c_double()
    return call_on(cs(fmu), f, "fmi2GetRealStatus", 0, ctypes.byref(value))


def case_get_integer_status(fmu, f):
    value = ctypes.c_int()
    return call_on(cs(fmu), f, "fmi2GetIntegerStatus", 0, ctypes.byref(value))


def case_get_boolean_status_before_init(fmu, f):
    value = ctypes.c_int()
    return call_on(cs(fmu, False), f, "fmi2GetBooleanStatus", 3, ctypes.byref(value))


def case_get_string_status_null(fmu, f):
    return call_on(cs(fmu), f, "fmi2GetStringStatus", 1, None)


def case_enter_event_mode_on_co_simulation(fmu, f):
    return call_on(cs(fmu), f, "fmi2EnterEventMode")


def case_new_discrete_states_null(fmu, f):
    m = me(fmu, "instantiated")
    m.fmu.setupExperiment(startTime=0.0)
    m.fmu.enterInitializationMode()
    m.fmu.exitInitializationMode()
    return call_on(m, f, "fmi2NewDiscreteStates", None)


def case_enter_continuous_time_mode_twice(fmu, f):
    return call_on(me(fmu), f, "fmi2EnterContinuousTimeMode")


def case_completed_integrator_step_null(fmu, f):
    return call_on(me(fmu), f, "fmi2CompletedIntegratorStep", 1, None, None)


def case_set_time_nan(fmu, f):
    return call_on(me(fmu), f, "fmi2SetTime", math.nan)


def case_set_continuous_states_wrong_count(fmu, f):
    m = me(fmu)
    return call_on(m, f, "fmi2SetContinuousStates", (ctypes.c_double * m.nx)(), m.nx - 1)


def case_set_continuous_states_null(fmu, f):
    m = me(fmu)
    return call_on(m, f, "fmi2SetContinuousStates", None, m.nx)


def case_get_derivatives_wrong_count(fmu, f):
    m = me(fmu)
    return call_on(m, f, "fmi2GetDerivatives", (ctypes.c_double * (m.nx + 1))(), m.nx + 1)


def case_get_continuous_states_null(fmu, f):
    m = me(fmu)
    return call_on(m, f, "fmi2GetContinuousStates", None, m.nx)


def case_get_nominals_wrong_count(fmu, f):
    m = me(fmu)
    return call_on(m, f, "fmi2GetNominalsOfContinuousStates", (ctypes.c_double * 1)(), 1)


def case_get_event_indicators(fmu, f):
    return call_on(me(fmu), f, "fmi2GetEventIndicators", (ctypes.c_double * 1)(), 1)


CASES = {name[5:]: fn for name, fn in dict(globals()).items() if name.startswith("case_")}
for _fn in ("fmi2GetBoolean", "fmi2GetString", "fmi2SetBoolean", "fmi2SetString"):
    CASES[_fn[4:].lower() + "_with_a_variable"] = boolean_or_string(_fn)


def run(fmu, name, f):
    status, subject = CASES[name](fmu, f)
    if isinstance(subject, list):  # instantiation: no instance, the messages themselves
        return {"case": name, "refused": bool(status), "messages": subject}
    return {"case": name, "status": int(status), "messages": subject.errors()
            + [m for s, _, m in subject.messages if s == 2]}


def functions_of(fmu_path):
    library = Model(fmu_path).fmu.dll._name
    functions = load_functions(library)
    dll = ctypes.CDLL(library)
    functions["fmi2Instantiate"] = dll.fmi2Instantiate
    functions["fmi2FreeInstance"] = dll.fmi2FreeInstance
    return functions


if __name__ == "__main__":
    fmu_path = sys.argv[1]
    functions = functions_of(fmu_path)
    for name in sys.argv[2:] or sorted(CASES):
        print(json.dumps(run(fmu_path, name, functions)), flush=True)
