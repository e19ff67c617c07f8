"""The FMI 3.0 face of the fuzzer tests/support/fmu_fuzz.py, which plays it against an FMI
3.0 FMU (the rules both versions share are fmu_fuzz.FmiCallRules):

    python tests/support/fmu_fuzz.py FMU [EXAMPLES]

What only FMI 3.0 has: the two instantiation functions (the co-simulation one with its
required intermediate variables and early returns), the experiment set up by
fmi3EnterInitializationMode, the independent variable time, nValues, fmi3DoStep with calls
made from inside the intermediate-update callback (reads of the required outputs, a read of
another, an illegal call, requests to return early), fmi3UpdateDiscreteStates and the counts
of states and event indicators. Prints what the intermediate updates did (FEATURES).
"""

from __future__ import annotations

import ctypes
import math
import os
import tempfile

from fmpy import extract, read_model_description
from fmu_fuzz import (
    CONT,
    ERROR,
    EVENT,
    GOOD_RPM,
    INIT,
    INSTANTIATED,
    NO_SUCH_VR,
    OK,
    READ,
    READABLE,
    STEP,
    FmiCallRules,
    valid_value,
)
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
)

P, B, D, Z, U = ctypes.c_void_p, ctypes.c_bool, ctypes.c_double, ctypes.c_size_t, ctypes.c_uint
LOG = ctypes.CFUNCTYPE(None, P, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
UPDATE = ctypes.CFUNCTYPE(None, P, D, B, B, B, B, ctypes.POINTER(B), ctypes.POINTER(D))

# The argument types after the instance of the fmi3 functions called here.
SIGNATURES = {
    "fmi3EnterInitializationMode": [B, D, D, B, D], "fmi3ExitInitializationMode": [],
    "fmi3EnterEventMode": [], "fmi3Terminate": [], "fmi3Reset": [],
    "fmi3SetDebugLogging": [B, Z, P], "fmi3GetFloat64": [P, Z, P, Z],
    "fmi3SetFloat64": [P, Z, P, Z], "fmi3GetInt32": [P, Z, P, Z], "fmi3SetInt32": [P, Z, P, Z],
    "fmi3GetBoolean": [P, Z, P, Z], "fmi3SetString": [P, Z, P, Z],
    "fmi3GetFMUState": [P], "fmi3SetFMUState": [P], "fmi3FreeFMUState": [P],
    "fmi3SerializedFMUStateSize": [P, P], "fmi3SerializeFMUState": [P, P, Z],
    "fmi3DeserializeFMUState": [P, Z, P], "fmi3UpdateDiscreteStates": [P] * 6,
    "fmi3EnterContinuousTimeMode": [], "fmi3CompletedIntegratorStep": [B, P, P],
    "fmi3SetTime": [D], "fmi3SetContinuousStates": [P, Z],
    "fmi3GetContinuousStateDerivatives": [P, Z], "fmi3GetEventIndicators": [P, Z],
    "fmi3GetContinuousStates": [P, Z], "fmi3GetNominalsOfContinuousStates": [P, Z],
    "fmi3GetNumberOfContinuousStates": [P], "fmi3GetNumberOfEventIndicators": [P],
    "fmi3DoStep": [D, D, B, P, P, P, P], "fmi3EnterStepMode": [],
    "fmi3EnterConfigurationMode": [], "fmi3ExitConfigurationMode": [],
    "fmi3GetClock": [P, Z, P], "fmi3EvaluateDiscreteStates": [],
    "fmi3GetDirectionalDerivative": [P, Z, P, Z, P, Z, P, Z],
    "fmi3GetOutputDerivatives": [P, Z, P, P, Z],
    "fmi3GetNumberOfVariableDependencies": [U, P],
}
# What the intermediate updates did over the run: reads of the required outputs, early returns.
FEATURES = {"intermediate reads": 0, "early returns": 0}
REQUIRED = ["Z", "phi", "U1"]  # the outputs the co-simulation instance reads in updates


class Library:
    """The FMU's binary with every fmi3 function typed, and its model description."""

    def __init__(self, fmu_path):
        self.md = read_model_description(fmu_path)
        unzipdir = extract(fmu_path, unzipdir=tempfile.mkdtemp(prefix="quadfmu-fuzz3-"))
        self.dll = ctypes.CDLL(os.path.join(unzipdir, "binaries", "x86_64-linux",
                                            "Quadcopter.so"))
        self.functions = {}
        for name, args in SIGNATURES.items():
            f = getattr(self.dll, name)
            f.argtypes, f.restype = [P, *args], ctypes.c_int
            self.functions[name] = f
        self.dll.fmi3GetVersion.restype = ctypes.c_char_p
        self.variables = {v.name: v for v in self.md.modelVariables}


class Fmi3Calls(FmiCallRules, RuleBasedStateMachine):
    library: Library | None = None
    FMI = "fmi3"
    FUNCTIONS = {"GetFMUstate": "fmi3GetFMUState", "SetFMUstate": "fmi3SetFMUState",
                 "FreeFMUstate": "fmi3FreeFMUState",
                 "SerializedFMUstateSize": "fmi3SerializedFMUStateSize",
                 "SerializeFMUstate": "fmi3SerializeFMUState",
                 "DeSerializeFMUstate": "fmi3DeserializeFMUState",
                 "GetDerivatives": "fmi3GetContinuousStateDerivatives"}
    BOOL = ctypes.c_bool
    EVENT_MODE_FROM = {CONT}  # FMI 3.0: not from event mode itself
    # Refused with harmless arguments: what this FMU does not provide.
    UNSUPPORTED = {"fmi3EnterStepMode": (), "fmi3EnterConfigurationMode": (),
                   "fmi3ExitConfigurationMode": (), "fmi3GetClock": (None, 0, None),
                   "fmi3EvaluateDiscreteStates": (),
                   "fmi3GetDirectionalDerivative": (None, 0, None, 0, None, 0, None, 0),
                   "fmi3GetOutputDerivatives": (None, 0, None, None, 0),
                   "fmi3GetNumberOfVariableDependencies": (1, None)}

    def __init__(self):
        super().__init__()
        self.c = None
        self.states = []
        self.calls = 0
        self.plan = None  # what the next intermediate update does
        self.in_update = []  # statuses of calls made inside intermediate updates
        self.update_times = []
        self.step_start = 0.0

    # ---- set-up and bookkeeping ---------------------------------------------------------

    # Most co-simulation instances allow early returns: those the intermediate updates ask for.
    @initialize(interface=st.sampled_from(["cs", "me"]),
                early=st.sampled_from([True, True, False]))
    def instantiate(self, interface, early):
        lib = self.library
        self.me, self.early_allowed = interface == "me", early and interface == "cs"
        self.nx = lib.md.numberOfContinuousStates
        self.variables = lib.variables
        self._log = LOG(lambda env, status, category, message: None)
        self._update = UPDATE(self.intermediate_update)
        token = lib.md.guid.encode()
        if self.me:
            f = lib.dll.fmi3InstantiateModelExchange
            f.argtypes, f.restype = [ctypes.c_char_p] * 3 + [B, B, P, LOG], P
            self.c = f(b"fuzz", token, b"", False, False, None, self._log)
        else:
            f = lib.dll.fmi3InstantiateCoSimulation
            f.argtypes = [ctypes.c_char_p] * 3 + [B, B, B, B, P, Z, P, LOG, UPDATE]
            f.restype = P
            required = (U * len(REQUIRED))(*[self.vr(n) for n in REQUIRED])
            self.c = f(b"fuzz", token, b"", False, False, False, self.early_allowed, required,
                       len(REQUIRED), None, self._log, self._update)
        assert self.c, "instantiation failed"
        self.phase, self.time, self.stop_time = INSTANTIATED, 0.0, None

    def teardown(self):
        if self.c is not None:
            self.free_saved_states()
            self.library.dll.fmi3FreeInstance.argtypes = [P]
            self.library.dll.fmi3FreeInstance(self.c)

    def call(self, fname, *args):
        self.calls += 1
        return self.library.functions[fname](self.c, *args)

    # ---- life cycle ---------------------------------------------------------------------

    @rule(start=st.sampled_from([0.0, 2.5, math.nan]),
          stop=st.sampled_from([None, 1e6, 1.0, -1.0]))
    def enter_initialization_mode(self, start, stop):
        status = self.call("fmi3EnterInitializationMode", False, 0.0, start, stop is not None,
                           0.0 if stop is None else stop)
        legal = self.phase == INSTANTIATED and math.isfinite(start) and (
            stop is None or stop >= start)
        if self.expect(status, legal, "fmi3EnterInitializationMode"):
            self.phase, self.time, self.stop_time = INIT, start, stop

    @rule(formulation=st.sampled_from([1, 2]), rpm=st.sampled_from(GOOD_RPM))
    def start_a_run(self, formulation, rpm):
        """The legal way from any phase to a running instance."""
        self.reset()
        self.set_formulation(formulation)
        self.set_real("n1", rpm)
        self.enter_initialization_mode(0.0, None)
        self.exit_initialization_mode()
        if self.me:
            self.update_discrete_states()
            self.enter_continuous_time_mode()
        assert self.phase == (CONT if self.me else STEP)

    @rule()
    def start_another_run(self):
        self.start_a_run(1, 3760.0)

    # ---- values -------------------------------------------------------------------------

    def set_real(self, name, value, n_values=1):
        status = self.call("fmi3SetFloat64", (U * 1)(self.vr(name)), 1, (D * 1)(value), n_values)
        legal = self.settable(name) and valid_value(name, value) and n_values == 1
        self.expect(status, legal, f"fmi3SetFloat64({name}={value})")

    @rule()
    def set_real_with_wrong_n_values(self):
        self.set_real("n1", 3760.0, n_values=2)

    @rule(value=st.sampled_from([1, 2, 0, 3]))
    def set_formulation(self, value):
        status = self.call("fmi3SetInt32", (U * 1)(self.vr("formulation")), 1,
                           (ctypes.c_int32 * 1)(value), 1)
        legal = self.phase in {INSTANTIATED, INIT} and value in (1, 2)
        self.expect(status, legal, f"fmi3SetInt32(formulation={value})")

    @rule(names=st.lists(st.sampled_from(READ + ["time", "no such vr"]), max_size=4))
    def get_real(self, names):
        vrs = [self.vr(n) for n in names]
        values = (D * max(1, len(vrs)))()
        status = self.call("fmi3GetFloat64", (U * max(1, len(vrs)))(*vrs), len(vrs), values,
                           len(vrs))
        legal = self.phase in READABLE and NO_SUCH_VR not in vrs
        if self.expect(status, legal, f"fmi3GetFloat64({names})"):
            assert all(math.isfinite(v) for v in values[:len(vrs)]), (names, list(values))
            if "time" in names:
                assert abs(values[names.index("time")] - self.time) < 1e-9

    @rule(fn=st.sampled_from(["fmi3GetBoolean", "fmi3SetString"]), n=st.sampled_from([0, 1]))
    def no_such_variables(self, fn, n):
        vrs, values = (U * 1)(1), (ctypes.c_void_p * 1)()
        status = self.call(fn, vrs, n, values, n)
        phases = READABLE if fn == "fmi3GetBoolean" else {INSTANTIATED, INIT, STEP, EVENT}
        self.expect(status, self.phase in phases and n == 0, f"{fn}(n={n})")

    # ---- co-simulation ------------------------------------------------------------------

    def intermediate_update(self, env, t, set_requested, get_allowed, finished,
                            can_return_early, early, when):
        self.update_times.append(t)
        plan = self.plan
        if plan == "read":
            values = (D * 2)()
            vrs = (U * 2)(self.vr("Z"), self.vr("U1"))
            status = self.library.functions["fmi3GetFloat64"](self.c, vrs, 2, values, 2)
            self.in_update.append(("read", status, math.isfinite(values[0])))
        elif plan == "read other":
            values = (D * 1)()
            status = self.library.functions["fmi3GetFloat64"](
                self.c, (U * 1)(self.vr("X")), 1, values, 1)
            self.in_update.append(("read other", status, True))
            self.plan = None
        elif plan == "illegal call":
            status = self.library.functions["fmi3Reset"](self.c)
            self.in_update.append(("illegal call", status, True))
            self.plan = None
        elif isinstance(plan, float) and can_return_early:
            early[0], when[0] = True, self.step_start + plan

    @precondition(lambda self: not self.me)
    @rule(h=st.sampled_from([0.003, 0.01, 0.1]), plan=st.sampled_from([None, "read", 0.0015]))
    def do_a_good_step(self, h, plan):
        self.do_step(0.0, h, plan)

    @precondition(lambda self: not self.me)
    @rule(plan=st.sampled_from(["read", 0.0015, 0.05, 0.0]))
    def do_a_watched_step(self, plan):
        """A running instance's step with the callback reading or asking to return early."""
        if self.phase != STEP:
            self.start_another_run()
        self.do_step(0.0, 0.1, plan)

    @precondition(lambda self: not self.me)
    @rule(offset=st.sampled_from([0.0] * 6 + [0.5, math.nan]),
          h=st.sampled_from([0.003, 0.01, 0.1] * 3 + [0.0, -0.01, math.inf]),
          plan=st.sampled_from([None, None, "read", "read other", "illegal call", 0.0015,
                                0.05]))
    def do_step(self, offset, h, plan):
        t = self.time + offset
        flags = [B(True) for _ in range(3)]
        last = D(-1.0)
        self.plan, self.in_update, self.update_times, self.step_start = plan, [], [], t
        status = self.call("fmi3DoStep", t, h, True, *[ctypes.byref(f) for f in flags],
                           ctypes.byref(last))
        good = (self.phase == STEP and offset == 0.0 and math.isfinite(h) and h > 0
                and (self.stop_time is None or t + h <= self.stop_time + 1e-9))
        legal = good and plan not in ("read other", "illegal call")
        if good and plan in ("read other", "illegal call"):
            assert [s for _, s, _ in self.in_update] == [ERROR], self.in_update
        if self.expect(status, legal, f"fmi3DoStep(t={t}, h={h}, {plan})"):
            assert not flags[0].value and not flags[1].value
            assert all(s == OK and finite for _, s, finite in self.in_update), self.in_update
            assert self.update_times and self.update_times[-1] == last.value
            # An early return the instance allows stops at the first sub-step end at or past
            # the requested time t + plan (the FMU's tolerance: 1e-9 relative), else the
            # step runs to t + h.
            requested = t + plan if isinstance(plan, float) and self.early_allowed else math.inf
            assert all(u < requested - 1e-9 * max(1.0, abs(u)) for u in self.update_times[:-1])
            FEATURES["intermediate reads"] += sum(1 for p, _, _ in self.in_update if p == "read")
            if flags[2].value:
                FEATURES["early returns"] += 1
                assert requested - 1e-9 * max(1.0, abs(last.value)) <= last.value < t + h
            else:
                assert last.value == t + h, (last.value, t, h)
            self.time = last.value

    # ---- Model Exchange -----------------------------------------------------------------

    @precondition(lambda self: self.me)
    @rule()
    def update_discrete_states(self):
        flags = [B(True) for _ in range(5)]
        t = D(-1.0)
        status = self.call("fmi3UpdateDiscreteStates", *[ctypes.byref(f) for f in flags],
                           ctypes.byref(t))
        if self.expect(status, self.phase == EVENT, "fmi3UpdateDiscreteStates"):
            assert not any(f.value for f in flags)

    @rule(fn=st.sampled_from(["fmi3GetNumberOfContinuousStates",
                              "fmi3GetNumberOfEventIndicators"]))
    def counts(self, fn):
        n = ctypes.c_size_t(99)
        if self.expect(self.call(fn, ctypes.byref(n)), self.me, fn):
            assert n.value == (self.nx if fn.endswith("ContinuousStates") else 0)

    @invariant()
    def library_answers(self):
        assert self.library.dll.fmi3GetVersion() == b"3.0"
