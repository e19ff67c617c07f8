"""Property-based fuzzing of the FMI call sequence and its arguments (hypothesis, stateful),
for an FMI 2.0 FMU or (with the state machine of tests/support/fmu3_fuzz.py) an FMI 3.0 one:

    python tests/support/fmu_fuzz.py FMU [EXAMPLES]

Run in a subprocess by tests/fmu/test_fmu_fuzz.py, so that a crash or a hang of the FMU fails a
test instead of the test run. A hypothesis state machine drives one instance, Model
Exchange or co-simulation, with any call in any order and with good and bad arguments. It
models the FMI 2.0 state machines (the phases and which call each allows, Test-FMUs' and the
standard's tables) and the FMU's documented value checks, and so knows for every call
whether it is legal: a legal call must return fmi2OK (fmi2Discard for a status kind the
function does not report) and leave every readable output finite; an illegal one must return
fmi2Error and move the instance to the error state, from which a saved FMU state or
fmi2Reset recovers it. Prints "examples: N" at the end.
"""

from __future__ import annotations

import ctypes
import math
import sys

from fmpy import read_model_description
from fmpy.fmi2 import fmi2EventInfo
from fmu_driver import Slave
from fmu_me_driver import Model
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    precondition,
    rule,
    run_state_machine_as_test,
)

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3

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
NX = 13  # the core's states; an extended model may append more (self.nx)

# Per function: [legal calls, illegal calls] over the whole run.
OUTCOMES: dict[str, list[int]] = {}

# FMI 2.0 phases as the model names them.
INSTANTIATED, INIT, STEP, TERMINATED, FAILED, EVENT, CONT = (
    "instantiated", "init", "step complete", "terminated", "error", "event", "continuous")
LIVE = {INSTANTIATED, INIT, STEP, TERMINATED, FAILED, EVENT, CONT}
READABLE = {INIT, STEP, TERMINATED, FAILED, EVENT, CONT}

# Values: the good ones keep every flight tame (near hover, steps of at most 1 s), so a legal
# call never fails for a reason the model cannot see; the bad ones are what the FMU refuses.
GOOD_RPM = [0.0, 3700.0, 3760.0, 3800.0]
BAD_RPM = [-1.0, math.nan, math.inf, -math.inf, 2e5]
PARAMS = {"m": [0.5, 1.0, 2.0], "Ixx": [0.01, 0.02], "Izz": [0.03], "g": [0.0, 9.81],
          "b": [0.0], "Jtp": [0.0, 1e-4], "internal_step": [1e-3, 5e-4, 1e-2]}
BAD_PARAMS = {"m": [0.0, -1.0, math.nan], "Ixx": [0.0, -0.01, math.inf], "Izz": [0.0],
              "g": [-9.81, math.nan], "b": [-1.0], "Jtp": [-1e-4],
              "internal_step": [0.0, -1e-3, math.inf]}
EXACT_OUTPUTS = ["X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r"]
CALCULATED = ["u", "qw", "U1", "U4", "state.X", "state.qw", "der(state.p)"]
READ = ["X", "Z", "phi", "theta", "psi", "Zdot", "p", "r", "u", "qw", "qz", "U1", "U2",
        "state.V1", "state.qx", "der(state.X)", "der(state.qw)", "m", "internal_step"]


def valid_value(name, value):
    """The FMU's documented range checks (fmu_src/Quadcopter/model.toml)."""
    if not math.isfinite(value):
        return False
    if name in ("n1", "n2", "n3", "n4"):
        return 0.0 <= value <= 1e5
    if name == "m":
        return 0.0 < value <= 1e4
    bounds = {"l": (1e-3, 100.0), "Ixx": (1e-9, 1e4), "Iyy": (1e-9, 1e4),
              "Izz": (1e-9, 1e4), "g": (0.0, 100.0), "b": (0.0, 1.0), "d": (0.0, 1.0),
              "Jtp": (0.0, 1.0)}
    if name == "internal_step":
        return value > 0.0
    if name in bounds:
        return bounds[name][0] <= value <= bounds[name][1]
    return True


class FmuStateRules:
    """The rules over saved FMU states that the FMI 2.0 and 3.0 state machines share: get,
    set and free one, and serialize one, damaged or not, and back. STATE_FUNCTIONS names the
    version's six functions; the machine keeps self.states, [(handle, (phase, time,
    stop_time))], and has call and expect."""

    STATE_FUNCTIONS: dict[str, str] = {}

    @rule()
    def get_state(self):
        handle = ctypes.c_void_p()
        fn = self.STATE_FUNCTIONS["get"]
        self.expect(self.call(fn, ctypes.byref(handle)), True, fn)
        self.states.append((handle, (self.phase, self.time, self.stop_time)))

    @precondition(lambda self: self.states)
    @rule(data=st.data())
    def set_state(self, data):
        handle, saved = data.draw(st.sampled_from(self.states))
        fn = self.STATE_FUNCTIONS["set"]
        if self.expect(self.call(fn, handle), True, fn):
            self.phase, self.time, self.stop_time = saved

    @precondition(lambda self: self.states)
    @rule(data=st.data())
    def free_state(self, data):
        handle, _ = self.states.pop(data.draw(st.integers(0, len(self.states) - 1)))
        fn = self.STATE_FUNCTIONS["free"]
        self.expect(self.call(fn, ctypes.byref(handle)), True, fn)

    @precondition(lambda self: self.states)
    @rule(data=st.data(), damage=st.sampled_from([None, "magic", "type", "phase", "size"]))
    def serialize_round_trip(self, data, damage):
        handle, saved = data.draw(st.sampled_from(self.states))
        size_fn, serialize_fn, deserialize_fn = (self.STATE_FUNCTIONS[k] for k in
                                                 ("size", "serialize", "deserialize"))
        size = ctypes.c_size_t()
        self.expect(self.call(size_fn, handle, ctypes.byref(size)), True, size_fn)
        blob = (ctypes.c_char * size.value)()
        self.expect(self.call(serialize_fn, handle, blob, size.value), True, serialize_fn)
        n = size.value
        # The serialized state's header: a magic word, then its type and its phase.
        if damage == "magic":
            blob[0] = b"X"
        elif damage == "type":
            blob[8] = b"\x7f"
        elif damage == "phase":
            blob[12] = b"\x7f"
        elif damage == "size":
            n -= 1
        out = ctypes.c_void_p()
        status = self.call(deserialize_fn, blob, n, ctypes.byref(out))
        if self.expect(status, damage is None, f"{deserialize_fn} ({damage})"):
            self.states.append((out, saved))


class FmuCalls(FmuStateRules, RuleBasedStateMachine):
    fmu_path = None
    functions = None
    STATE_FUNCTIONS = {"get": "fmi2GetFMUstate", "set": "fmi2SetFMUstate",
                       "free": "fmi2FreeFMUstate", "size": "fmi2SerializedFMUstateSize",
                       "serialize": "fmi2SerializeFMUstate",
                       "deserialize": "fmi2DeSerializeFMUstate"}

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
        if FmuCalls.functions is None:
            FmuCalls.functions = load_functions(self.inst.fmu.dll._name)
        self.phase = INSTANTIATED
        self.time = 0.0
        self.stop_time = None

    def teardown(self):
        if self.inst is not None:
            for handle, _ in self.states:
                self.call("fmi2FreeFMUstate", ctypes.byref(handle))
            self.inst.free()

    def call(self, fname, *args):
        self.calls += 1
        return self.functions[fname](self.inst.c, *args)

    def expect(self, status, legal, what, *, discard=False):
        """A legal call returns OK (or Discard), an illegal one Error and moves to error."""
        OUTCOMES.setdefault(what.split("(")[0].split(" ")[0], [0, 0])[0 if legal else 1] += 1
        if legal:
            wanted = DISCARD if discard else OK
            assert status == wanted, f"{what} in {self.phase}: {status}, expected {wanted}"
        else:
            assert status == ERROR, f"{what} in {self.phase}: {status}, expected fmi2Error"
            self.phase = FAILED
        return legal

    def settable(self, name):
        var = self.inst.variables.get(name)
        if var is None:
            return False
        if var.causality == "input":
            return self.phase in {INSTANTIATED, INIT, STEP, EVENT, CONT}
        if var.causality == "parameter":
            return self.phase in {INSTANTIATED, INIT}
        if var.causality == "output" and var.initial == "exact":
            return self.phase in {INSTANTIATED, INIT}
        return False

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

    @rule()
    def exit_initialization_mode(self):
        if self.expect(self.call("fmi2ExitInitializationMode"), self.phase == INIT,
                       "fmi2ExitInitializationMode"):
            self.phase = EVENT if self.me else STEP

    @rule()
    def terminate(self):
        legal = self.phase in ({EVENT, CONT} if self.me else {STEP})
        if self.expect(self.call("fmi2Terminate"), legal, "fmi2Terminate"):
            self.phase = TERMINATED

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

    @precondition(lambda self: self.me)
    @rule(h=st.sampled_from([0.001, 0.01]))
    def integrate_one_euler_step(self, h):
        """What an importer's integrator does in continuous-time mode (if in it)."""
        self.set_time(self.time + h)
        if self.phase == CONT:
            x = (ctypes.c_double * self.nx)()
            dx = (ctypes.c_double * self.nx)()
            self.expect(self.call("fmi2GetContinuousStates", x, self.nx), True,
                        "fmi2GetContinuousStates")
            self.expect(self.call("fmi2GetDerivatives", dx, self.nx), True, "fmi2GetDerivatives")
            new = (ctypes.c_double * self.nx)(*[a + h * b for a, b in zip(x, dx, strict=True)])
            self.expect(self.call("fmi2SetContinuousStates", new, self.nx), True,
                        "fmi2SetContinuousStates")
            self.completed_integrator_step()

    @rule()
    def reset(self):
        self.expect(self.call("fmi2Reset"), True, "fmi2Reset")
        self.phase, self.time, self.stop_time = INSTANTIATED, 0.0, None

    @rule(on=st.booleans(), category=st.sampled_from([None, b"logStatusError", b"logCalls",
                                                      b"noSuchCategory"]))
    def set_debug_logging(self, on, category):
        cats = (ctypes.c_char_p * 1)(category) if category else None
        status = self.call("fmi2SetDebugLogging", on, 1 if category else 0, cats)
        self.expect(status, category != b"noSuchCategory", "fmi2SetDebugLogging")

    # ---- values -------------------------------------------------------------------------

    @rule(name=st.sampled_from(["n1", "n2", "n3", "n4"]),
          value=st.sampled_from(GOOD_RPM * 2 + BAD_RPM))
    def set_rpm(self, name, value):
        self.set_real(name, value)

    @rule(data=st.data())
    def set_parameter(self, data):
        name = data.draw(st.sampled_from(sorted(PARAMS)))
        self.set_real(name, data.draw(st.sampled_from(PARAMS[name] + BAD_PARAMS[name])))

    @rule(name=st.sampled_from(EXACT_OUTPUTS + CALCULATED + ["no such vr"]),
          value=st.sampled_from([0.0, 1.5, -2.0, math.nan]))
    def set_other(self, name, value):
        self.set_real(name, value)

    def set_real(self, name, value):
        var = self.inst.variables.get(name)
        vr = var.valueReference if var else 9999
        status = self.call("fmi2SetReal", (ctypes.c_uint * 1)(vr), 1,
                           (ctypes.c_double * 1)(value))
        legal = self.phase in {INSTANTIATED, INIT, STEP, EVENT, CONT} and \
            self.settable(name) and valid_value(name, value)
        self.expect(status, legal, f"fmi2SetReal({name}={value})")

    @rule(value=st.sampled_from([1, 2, 0, 3]))
    def set_formulation(self, value):
        vr = self.inst.variables["formulation"].valueReference
        status = self.call("fmi2SetInteger", (ctypes.c_uint * 1)(vr), 1,
                           (ctypes.c_int * 1)(value))
        legal = self.phase in {INSTANTIATED, INIT} and value in (1, 2)
        self.expect(status, legal, f"fmi2SetInteger(formulation={value})")

    @rule(names=st.lists(st.sampled_from(READ + ["no such vr"]), min_size=0, max_size=4))
    def get_real(self, names):
        vrs = [self.inst.variables[n].valueReference if n in self.inst.variables else 9999
               for n in names]
        values = (ctypes.c_double * max(1, len(vrs)))()
        status = self.call("fmi2GetReal", (ctypes.c_uint * max(1, len(vrs)))(*vrs), len(vrs),
                           values)
        legal = self.phase in READABLE and 9999 not in vrs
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

    @rule(fn=st.sampled_from(["fmi2CancelStep", "fmi2SetRealInputDerivatives",
                              "fmi2GetRealOutputDerivatives",
                              "fmi2GetDirectionalDerivative"]))
    def unsupported(self, fn):
        args = {"fmi2CancelStep": (), "fmi2SetRealInputDerivatives": (None, 0, None, None),
                "fmi2GetRealOutputDerivatives": (None, 0, None, None),
                "fmi2GetDirectionalDerivative": (None, 0, None, 0, None, None)}[fn]
        self.expect(self.call(fn, *args), False, fn)

    # ---- Model Exchange -----------------------------------------------------------------

    @precondition(lambda self: self.me)
    @rule()
    def enter_event_mode(self):
        legal = self.me and self.phase in {EVENT, CONT}
        if self.expect(self.call("fmi2EnterEventMode"), legal, "fmi2EnterEventMode"):
            self.phase = EVENT

    @precondition(lambda self: self.me)
    @rule()
    def new_discrete_states(self):
        info = fmi2EventInfo()
        status = self.call("fmi2NewDiscreteStates", ctypes.byref(info))
        if self.expect(status, self.me and self.phase == EVENT, "fmi2NewDiscreteStates"):
            assert not info.newDiscreteStatesNeeded and not info.nextEventTimeDefined

    @precondition(lambda self: self.me)
    @rule()
    def enter_continuous_time_mode(self):
        legal = self.me and self.phase == EVENT
        if self.expect(self.call("fmi2EnterContinuousTimeMode"), legal,
                       "fmi2EnterContinuousTimeMode"):
            self.phase = CONT

    @precondition(lambda self: self.me)
    @rule()
    def completed_integrator_step(self):
        event, terminate = ctypes.c_int(1), ctypes.c_int(1)
        status = self.call("fmi2CompletedIntegratorStep", 1, ctypes.byref(event),
                           ctypes.byref(terminate))
        if self.expect(status, self.me and self.phase == CONT, "fmi2CompletedIntegratorStep"):
            assert event.value == 0 and terminate.value == 0

    @precondition(lambda self: self.me)
    @rule(t=st.sampled_from([0.0, 0.5, 3.0] * 2 + [math.nan, math.inf]))
    def set_time(self, t):
        legal = self.me and self.phase in {EVENT, CONT} and math.isfinite(t)
        if self.expect(self.call("fmi2SetTime", ctypes.c_double(t)), legal,
                       f"fmi2SetTime({t})"):
            self.time = t

    @precondition(lambda self: self.me)
    @rule(change=st.sampled_from(["same", "move", "scale q"] * 2 + ["nan", "zero q", "nx"]))
    def set_continuous_states(self, change):
        legal_phase = self.phase == CONT
        current = (ctypes.c_double * self.nx)()
        if legal_phase:  # start from the FMU's own vector, so appended states stay valid
            self.expect(self.call("fmi2GetContinuousStates", current, self.nx), True,
                        "fmi2GetContinuousStates")
        x = [0.0, 0.0, 1.0, 0.1, 0.0, -0.1, 0.2, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0]
        x += list(current)[NX:]
        if change == "move":
            x[0], x[6] = 0.5, -0.3
        elif change == "scale q":
            x[9:NX] = [0.5, 0.5, 0.5, 0.5 + 1e-3]
        elif change == "nan":
            x[4] = math.nan
        elif change == "zero q":
            x[9:NX] = [0.0] * 4
        status = self.call("fmi2SetContinuousStates", (ctypes.c_double * self.nx)(*x),
                           self.nx - 1 if change == "nx" else self.nx)
        legal = legal_phase and change not in ("nan", "zero q", "nx")
        self.expect(status, legal, f"fmi2SetContinuousStates({change})")

    @precondition(lambda self: self.me)
    @rule(fn=st.sampled_from(["fmi2GetDerivatives", "fmi2GetContinuousStates",
                              "fmi2GetNominalsOfContinuousStates"]),
          n=st.sampled_from(["nx", "nx", 0, "nx + 1"]))
    def get_state_vector(self, fn, n):
        n = {"nx": self.nx, "nx + 1": self.nx + 1}.get(n, n)
        values = (ctypes.c_double * (self.nx + 1))()
        status = self.call(fn, values, n)
        phases = {"fmi2GetDerivatives": {EVENT, CONT, TERMINATED, FAILED},
                  "fmi2GetContinuousStates": {INIT, EVENT, CONT, TERMINATED, FAILED},
                  "fmi2GetNominalsOfContinuousStates":
                      {INSTANTIATED, EVENT, CONT, TERMINATED, FAILED}}[fn]
        if self.expect(status, self.me and self.phase in phases and n == self.nx, f"{fn}({n})"):
            assert all(math.isfinite(v) for v in values[:self.nx])

    @precondition(lambda self: self.me)
    @rule(ni=st.sampled_from([0, 0, 1]))
    def get_event_indicators(self, ni):
        values = (ctypes.c_double * 2)()
        legal = self.me and self.phase in {INIT, EVENT, CONT, TERMINATED, FAILED} and ni == 0
        self.expect(self.call("fmi2GetEventIndicators", values, ni), legal,
                    f"fmi2GetEventIndicators({ni})")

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


def run(machine, examples, fmi, features=None):
    """Plays `examples` sequences of `machine` and prints the legal and illegal calls per
    function, the `features` counted, and "examples: N, fmiN calls: M"."""
    stats = {"examples": 0, "calls": 0}
    original_teardown = machine.teardown

    def counting_teardown(self):
        stats["examples"] += 1
        stats["calls"] += self.calls
        original_teardown(self)

    machine.teardown = counting_teardown
    run_state_machine_as_test(machine, settings=settings(
        max_examples=examples, stateful_step_count=40, deadline=None, derandomize=True,
        database=None, suppress_health_check=list(HealthCheck)))
    for name, (legal, illegal) in sorted(OUTCOMES.items()):
        print(f"{name}: {legal} legal, {illegal} illegal")
    for name, count in (features or {}).items():
        print(f"{name}: {count}")
    print(f"examples: {stats['examples']}, {fmi} calls: {stats['calls']}")


def main(fmu_path, examples=None):
    """Fuzzes the FMU at `fmu_path` with the state machine of its FMI version."""
    if read_model_description(fmu_path).fmiVersion.startswith("3"):
        import fmu3_fuzz

        fmu3_fuzz.Fmi3Calls.library = fmu3_fuzz.Library(fmu_path)
        run(fmu3_fuzz.Fmi3Calls, examples or 200, "fmi3", fmu3_fuzz.FEATURES)
    else:
        FmuCalls.fmu_path = fmu_path
        run(FmuCalls, examples or 300, "fmi2")


if __name__ == "__main__":
    # As the module fmu_fuzz, the one fmu3_fuzz imports, so that both count in one OUTCOMES.
    import fmu_fuzz

    fmu_fuzz.main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else None)
