"""The FMI 2.0 face of the fuzzer tests/support/fmu_fuzz.py, which plays it against an FMI
2.0 FMU (the rules both versions share are fmu_fuzz.FmiCallRules):

    python tests/support/fmu_fuzz.py FMU [EXAMPLES]

What only FMI 2.0 has: fmi2Instantiate through fmpy's drivers with the standard's memory
callbacks, fmi2SetupExperiment before initialisation, fmi2DoStep without intermediate
updates, the status inquiries (fmi2GetStatus and the others, fmi2Discard for a kind one does
not report), fmi2NewDiscreteStates and the calls of the other interface, always refused.
load_functions also serves tests/support/fmu_failures.py.
"""

from __future__ import annotations

import ctypes
import math

from fmpy.fmi2 import fmi2EventInfo
from fmu_driver import Slave
from fmu_fuzz import (
    CONT,
    EVENT,
    GOOD_RPM,
    INIT,
    INSTANTIATED,
    NO_SUCH_VR,
    READ,
    READABLE,
    STEP,
    TERMINATED,
    FmiCallRules,
    valid_value,
)
from fmu_me_driver import Model
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, precondition, rule

# The argument types of the fmi2 functions called here (fmi2FunctionTypes.h), after the
# instance: sizes must go as size_t and reals as double, whatever Python passes.
P, N, D, Z = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_size_t
SIGNATURES = {
    "fmi2SetupExperiment": [N, D, D, N, D], "fmi2EnterInitializationMode": [],
    "fmi2ExitInitializationMode": [], "fmi2Terminate": [], "fmi2Reset": [],
    "fmi2SetDebugLogging": [N, Z, P], "fmi2SetReal": [P, Z, P], "fmi2SetInteger": [P, Z, P],
    "fmi2GetReal": [P, Z, P], "fmi2GetInteger": [P, Z, P], "fmi2GetBoolean": [P, Z, P],
    "fmi2GetString": [P, Z, P], "fmi2SetBoolean": [P, Z, P], "fmi2SetString": [P, Z, P],
    "fmi2DoStep": [D, D, N], "fmi2GetStatus": [N, P],
    "fmi2GetRealStatus": [N, P], "fmi2GetIntegerStatus": [N, P],
    "fmi2GetBooleanStatus": [N, P], "fmi2GetStringStatus": [N, P], "fmi2CancelStep": [],
    "fmi2SetRealInputDerivatives": [P, Z, P, P], "fmi2GetRealOutputDerivatives": [P, Z, P, P],
    "fmi2GetDirectionalDerivative": [P, Z, P, Z, P, P], "fmi2GetFMUstate": [P],
    "fmi2SetFMUstate": [P], "fmi2FreeFMUstate": [P], "fmi2SerializedFMUstateSize": [P, P],
    "fmi2SerializeFMUstate": [P, P, Z], "fmi2DeSerializeFMUstate": [P, Z, P],
    "fmi2EnterEventMode": [], "fmi2NewDiscreteStates": [P], "fmi2EnterContinuousTimeMode": [],
    "fmi2CompletedIntegratorStep": [N, P, P], "fmi2SetTime": [D],
    "fmi2SetContinuousStates": [P, Z], "fmi2GetDerivatives": [P, Z],
    "fmi2GetEventIndicators": [P, Z], "fmi2GetContinuousStates": [P, Z],
    "fmi2GetNominalsOfContinuousStates": [P, Z],
}


def load_functions(library_path):
    """Every fmi2 function of the binary, typed, from a handle of our own."""
    dll = ctypes.CDLL(library_path)
    functions = {}
    for name, args in SIGNATURES.items():
        f = getattr(dll, name)
        f.argtypes, f.restype = [P, *args], ctypes.c_int
        functions[name] = f
    return functions


class Fmi2Calls(FmiCallRules, RuleBasedStateMachine):
    fmu_path = None
    functions = None
    FMI = "fmi2"
    EVENT_MODE_FROM = {EVENT, CONT}
    UNSUPPORTED = {"fmi2CancelStep": (), "fmi2SetRealInputDerivatives": (None, 0, None, None),
                   "fmi2GetRealOutputDerivatives": (None, 0, None, None),
                   "fmi2GetDirectionalDerivative": (None, 0, None, 0, None, None)}

    def __init__(self):
        super().__init__()
        self.inst = None
        self.states = []        # (handle, phase it restores)
        self.calls = 0

    # ---- set-up and the model's bookkeeping ---------------------------------------------

    @initialize(interface=st.sampled_from(["cs", "me"]))
    def instantiate(self, interface):
        self.me = interface == "me"
        self.inst = (Model if self.me else Slave)(self.fmu_path, logging_on=False)
        self.nx = self.inst.md.numberOfContinuousStates
        self.variables = self.inst.variables
        if Fmi2Calls.functions is None:
            Fmi2Calls.functions = load_functions(self.inst.fmu.dll._name)
        self.phase = INSTANTIATED
        self.time = 0.0
        self.stop_time = None

    def teardown(self):
        if self.inst is not None:
            self.free_saved_states()
            self.inst.free()

    def call(self, fname, *args):
        self.calls += 1
        return self.functions[fname](self.inst.c, *args)

    # ---- life cycle ---------------------------------------------------------------------

    @rule(start=st.sampled_from([0.0, 2.5, math.nan]),
          stop=st.sampled_from([None, 1e6, 1.0, -1.0]))
    def setup_experiment(self, start, stop):
        status = self.call("fmi2SetupExperiment", 0, ctypes.c_double(0.0),
                           ctypes.c_double(start), stop is not None,
                           ctypes.c_double(0.0 if stop is None else stop))
        legal = self.phase == INSTANTIATED and math.isfinite(start) and (
            stop is None or stop >= start)
        if self.expect(status, legal, "fmi2SetupExperiment"):
            self.time, self.stop_time = start, stop

    @rule()
    def enter_initialization_mode(self):
        if self.expect(self.call("fmi2EnterInitializationMode"), self.phase == INSTANTIATED,
                       "fmi2EnterInitializationMode"):
            self.phase = INIT

    @rule(formulation=st.sampled_from([1, 2]), rpm=st.sampled_from(GOOD_RPM),
          z=st.sampled_from([0.0, 1.5]))
    def start_a_run(self, formulation, rpm, z):
        """The legal way from any phase to a running instance, so that the sequences also
        explore stepping and continuous-time mode, not only what an error leaves."""
        self.reset()
        self.setup_experiment(0.0, None)
        self.set_formulation(formulation)
        self.set_real("n1", rpm)
        self.set_real("Z", z)
        self.enter_initialization_mode()
        self.exit_initialization_mode()
        if self.me:
            self.new_discrete_states()
            self.enter_continuous_time_mode()
        assert self.phase == (CONT if self.me else STEP)

    @rule(formulation=st.sampled_from([1, 2]))
    def start_another_run(self, formulation):
        """The same, a second rule so that running instances are common."""
        self.start_a_run(formulation, 3760.0, 0.0)

    @precondition(lambda self: not self.me)
    @rule(h=st.sampled_from([0.01, 0.1, 1.0]))
    def do_a_good_step(self, h):
        self.do_step(0.0, h)

    # ---- values -------------------------------------------------------------------------

    def set_real(self, name, value):
        status = self.call("fmi2SetReal", (ctypes.c_uint * 1)(self.vr(name)), 1,
                           (ctypes.c_double * 1)(value))
        legal = self.settable(name) and valid_value(name, value)
        self.expect(status, legal, f"fmi2SetReal({name}={value})")

    @rule(value=st.sampled_from([1, 2, 0, 3]))
    def set_formulation(self, value):
        status = self.call("fmi2SetInteger", (ctypes.c_uint * 1)(self.vr("formulation")), 1,
                           (ctypes.c_int * 1)(value))
        legal = self.phase in {INSTANTIATED, INIT} and value in (1, 2)
        self.expect(status, legal, f"fmi2SetInteger(formulation={value})")

    @rule(names=st.lists(st.sampled_from(READ + ["no such vr"]), min_size=0, max_size=4))
    def get_real(self, names):
        vrs = [self.vr(n) for n in names]
        values = (ctypes.c_double * max(1, len(vrs)))()
        status = self.call("fmi2GetReal", (ctypes.c_uint * max(1, len(vrs)))(*vrs), len(vrs),
                           values)
        legal = self.phase in READABLE and NO_SUCH_VR not in vrs
        if self.expect(status, legal, f"fmi2GetReal({names})"):
            assert all(math.isfinite(v) for v in values[:len(vrs)]), (names, list(values))

    @rule(null=st.sampled_from(["vr", "value"]))
    def get_real_null(self, null):
        vrs = (ctypes.c_uint * 1)(10)
        values = (ctypes.c_double * 1)()
        status = self.call("fmi2GetReal", None if null == "vr" else vrs, 1,
                           None if null == "value" else values)
        self.expect(status, False, f"fmi2GetReal with NULL {null}")

    # ---- co-simulation ------------------------------------------------------------------

    @precondition(lambda self: not self.me)
    # Mostly legal steps: an illegal one ends the flight until a reset or a restore.
    @rule(offset=st.sampled_from([0.0] * 6 + [0.5, -0.25, math.nan]),
          h=st.sampled_from([0.01, 0.1, 1.0] * 3 + [0.0, -0.01, math.nan, math.inf]))
    def do_step(self, offset, h):
        t = self.time + offset
        status = self.call("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)
        legal = (not self.me and self.phase == STEP and offset == 0.0 and math.isfinite(h)
                 and h > 0 and (self.stop_time is None or t + h <= self.stop_time + 1e-9))
        if self.expect(status, legal, f"fmi2DoStep(t={t}, h={h})"):
            self.time = t + h

    # The status kind each inquiry reports (fmi2DoStepStatus 0, fmi2PendingStatus 1,
    # fmi2LastSuccessfulTime 2, fmi2Terminated 3); fmi2GetIntegerStatus reports none.
    STATUS = {"fmi2GetStatus": (ctypes.c_int, 0), "fmi2GetRealStatus": (ctypes.c_double, 2),
              "fmi2GetIntegerStatus": (ctypes.c_int, None),
              "fmi2GetBooleanStatus": (ctypes.c_int, 3),
              "fmi2GetStringStatus": (ctypes.c_char_p, 1)}

    @precondition(lambda self: not self.me)
    @rule(fn=st.sampled_from(sorted(STATUS)), kind=st.integers(0, 3))
    def status_inquiry(self, fn, kind):
        ctype, reports = self.STATUS[fn]
        value = ctype()
        status = self.call(fn, kind, ctypes.byref(value))
        legal = not self.me and self.phase in {STEP, TERMINATED}
        self.expect(status, legal, f"{fn}({kind})", discard=kind != reports)
        if legal and kind == reports == 2:
            assert abs(value.value - self.time) < 1e-9

    # ---- Model Exchange -----------------------------------------------------------------

    @precondition(lambda self: self.me)
    @rule()
    def new_discrete_states(self):
        info = fmi2EventInfo()
        status = self.call("fmi2NewDiscreteStates", ctypes.byref(info))
        if self.expect(status, self.me and self.phase == EVENT, "fmi2NewDiscreteStates"):
            assert not info.newDiscreteStatesNeeded and not info.nextEventTimeDefined

    # A function of the other interface, with harmless arguments: always refused.
    OTHER = {False: [("fmi2EnterEventMode", ()), ("fmi2EnterContinuousTimeMode", ()),
                     ("fmi2SetTime", (0.0,)), ("fmi2GetEventIndicators", (None, 0)),
                     ("fmi2GetNominalsOfContinuousStates", (None, 0)),
                     ("fmi2GetContinuousStates", (None, 0)), ("fmi2GetDerivatives", (None, 0))],
             True: [("fmi2DoStep", (0.0, 0.01, 1)), ("fmi2CancelStep", ()),
                    ("fmi2GetRealStatus", (2, None)), ("fmi2GetStatus", (0, None))]}

    @rule(data=st.data())
    def call_the_other_interface(self, data):
        fn, args = data.draw(st.sampled_from(self.OTHER[self.me]))
        self.expect(self.call(fn, *args), False, f"{fn} (other interface)")

    @invariant()
    def instance_alive(self):
        if self.inst is not None:
            # Whatever happened, the version is still answered (the library is sound).
            assert self.inst.fmu._functions["fmi2GetVersion"]() == b"2.0"

