"""Property-based fuzzing of the FMI call sequence and its arguments (hypothesis, stateful),
for an FMI 2.0 or an FMI 3.0 Quadcopter FMU:

    python tests/support/fmu_fuzz.py FMU [EXAMPLES]

Run in a subprocess by tests/fmu/test_fmu_fuzz.py, so that a crash or a hang of the FMU fails a
test instead of the test run. A hypothesis state machine drives one instance, Model
Exchange or co-simulation, with any call in any order and with good and bad arguments. It
models the FMI state machines (the phases and which call each allows, Test-FMUs' and the
standards' tables) and the FMU's documented value checks, and so knows for every call
whether it is legal: a legal call must return OK (Discard for a status kind an fmi2 inquiry
does not report) and leave every readable output finite; an illegal one must return Error
and move the instance to the error state, from which a saved FMU state or a reset recovers
it. Prints the legal and illegal calls per function and "examples: N, fmiN calls: M".

This module holds the machine's rules that are the same in both versions (FmiCallRules,
over the names and types each version gives) and the values they use;
tests/support/fmu2_fuzz.py and fmu3_fuzz.py hold what only one version has (instantiation,
setup, stepping, the status inquiries, the intermediate updates).
"""

from __future__ import annotations

import ctypes
import math
import sys

from fmpy import read_model_description
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import precondition, rule, run_state_machine_as_test

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
NX = 13  # the core's states; an extended model may append more (self.nx)

# Per function: [legal calls, illegal calls] over the whole run.
OUTCOMES: dict[str, list[int]] = {}

# The phases of both versions' state machines as the model names them (FMI 3.0's step mode
# is FMI 2.0's step complete).
INSTANTIATED, INIT, STEP, TERMINATED, FAILED, EVENT, CONT = (
    "instantiated", "init", "step", "terminated", "error", "event", "continuous")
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
NO_SUCH_VR = 9999  # the value reference of "no such vr"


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


class FmiCallRules:
    """The rules both versions' machines share: the life cycle's common calls, the values,
    saved FMU states and Model Exchange's continuous-time calls. A version's machine names
    its functions (FMI, the prefix; FUNCTIONS, those named otherwise than by the prefix),
    gives its Boolean type (BOOL), the phases fmiNEnterEventMode is legal in
    (EVENT_MODE_FROM) and the functions it refuses with their harmless arguments
    (UNSUPPORTED), and has self.variables (name -> model variable), self.states,
    [(handle, (phase, time, stop_time))], call(fn, *args) and set_real(name, value)."""

    FMI = ""
    FUNCTIONS: dict[str, str] = {}
    BOOL = ctypes.c_int
    EVENT_MODE_FROM: set[str] = set()
    UNSUPPORTED: dict[str, tuple] = {}

    def fn(self, name):
        """The version's name of the function `name` (FUNCTIONS' key, or the prefix's)."""
        return self.FUNCTIONS.get(name) or self.FMI + name

    def expect(self, status, legal, what, *, discard=False):
        """A legal call returns OK (or Discard), an illegal one Error and moves to error."""
        OUTCOMES.setdefault(what.split("(")[0].split(" ")[0], [0, 0])[0 if legal else 1] += 1
        if legal:
            wanted = DISCARD if discard else OK
            assert status == wanted, f"{what} in {self.phase}: {status}, expected {wanted}"
        else:
            assert status == ERROR, f"{what} in {self.phase}: {status}, expected {self.FMI}Error"
            self.phase = FAILED
        return legal

    def vr(self, name):
        var = self.variables.get(name)
        return NO_SUCH_VR if var is None else var.valueReference

    def settable(self, name):
        var = self.variables.get(name)
        if var is None:
            return False
        if var.causality == "input":
            return self.phase in {INSTANTIATED, INIT, STEP, EVENT, CONT}
        if var.causality == "parameter":
            return self.phase in {INSTANTIATED, INIT}
        if var.causality == "output" and var.initial == "exact":
            return self.phase in {INSTANTIATED, INIT}
        return False  # calculated outputs, the states, FMI 3.0's independent time

    # ---- life cycle ---------------------------------------------------------------------

    @rule()
    def exit_initialization_mode(self):
        fn = self.fn("ExitInitializationMode")
        if self.expect(self.call(fn), self.phase == INIT, fn):
            self.phase = EVENT if self.me else STEP

    @rule()
    def terminate(self):
        fn = self.fn("Terminate")
        if self.expect(self.call(fn), self.phase in ({EVENT, CONT} if self.me else {STEP}), fn):
            self.phase = TERMINATED

    @rule()
    def reset(self):
        self.expect(self.call(self.fn("Reset")), True, self.fn("Reset"))
        self.phase, self.time, self.stop_time = INSTANTIATED, 0.0, None

    @rule(on=st.booleans(), category=st.sampled_from([None, b"logStatusError", b"logCalls",
                                                      b"noSuchCategory"]))
    def set_debug_logging(self, on, category):
        cats = (ctypes.c_char_p * 1)(category) if category else None
        fn = self.fn("SetDebugLogging")
        status = self.call(fn, on, 1 if category else 0, cats)
        self.expect(status, category != b"noSuchCategory", fn)

    @rule(data=st.data())
    def unsupported(self, data):
        fn = data.draw(st.sampled_from(sorted(self.UNSUPPORTED)))
        self.expect(self.call(fn, *self.UNSUPPORTED[fn]), False, fn)

    # ---- values -------------------------------------------------------------------------

    @rule(name=st.sampled_from(["n1", "n2", "n3", "n4"]),
          value=st.sampled_from(GOOD_RPM * 2 + BAD_RPM))
    def set_rpm(self, name, value):
        self.set_real(name, value)

    @rule(data=st.data())
    def set_parameter(self, data):
        name = data.draw(st.sampled_from(sorted(PARAMS)))
        self.set_real(name, data.draw(st.sampled_from(PARAMS[name] + BAD_PARAMS[name])))

    @rule(name=st.sampled_from(EXACT_OUTPUTS + CALCULATED + ["time", "no such vr"]),
          value=st.sampled_from([0.0, 1.5, -2.0, math.nan]))
    def set_other(self, name, value):
        self.set_real(name, value)

    # ---- FMU states ---------------------------------------------------------------------

    def free_saved_states(self):
        """Frees the FMU states still held (the machine's teardown, before the instance)."""
        for handle, _ in self.states:
            self.call(self.fn("FreeFMUstate"), ctypes.byref(handle))

    @rule()
    def get_state(self):
        handle = ctypes.c_void_p()
        fn = self.fn("GetFMUstate")
        self.expect(self.call(fn, ctypes.byref(handle)), True, fn)
        self.states.append((handle, (self.phase, self.time, self.stop_time)))

    @precondition(lambda self: self.states)
    @rule(data=st.data())
    def set_state(self, data):
        handle, saved = data.draw(st.sampled_from(self.states))
        fn = self.fn("SetFMUstate")
        if self.expect(self.call(fn, handle), True, fn):
            self.phase, self.time, self.stop_time = saved

    @precondition(lambda self: self.states)
    @rule(data=st.data())
    def free_state(self, data):
        handle, _ = self.states.pop(data.draw(st.integers(0, len(self.states) - 1)))
        fn = self.fn("FreeFMUstate")
        self.expect(self.call(fn, ctypes.byref(handle)), True, fn)

    @precondition(lambda self: self.states)
    @rule(data=st.data(), damage=st.sampled_from([None, "magic", "type", "phase", "size"]))
    def serialize_round_trip(self, data, damage):
        handle, saved = data.draw(st.sampled_from(self.states))
        size_fn, serialize_fn, deserialize_fn = (self.fn(k) for k in (
            "SerializedFMUstateSize", "SerializeFMUstate", "DeSerializeFMUstate"))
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

    # ---- Model Exchange -----------------------------------------------------------------

    @precondition(lambda self: self.me)
    @rule()
    def enter_event_mode(self):
        fn = self.fn("EnterEventMode")
        if self.expect(self.call(fn), self.phase in self.EVENT_MODE_FROM, fn):
            self.phase = EVENT

    @precondition(lambda self: self.me)
    @rule()
    def enter_continuous_time_mode(self):
        fn = self.fn("EnterContinuousTimeMode")
        if self.expect(self.call(fn), self.phase == EVENT, fn):
            self.phase = CONT

    @precondition(lambda self: self.me)
    @rule()
    def completed_integrator_step(self):
        event, terminate = self.BOOL(1), self.BOOL(1)
        fn = self.fn("CompletedIntegratorStep")
        status = self.call(fn, self.BOOL(1), ctypes.byref(event), ctypes.byref(terminate))
        if self.expect(status, self.phase == CONT, fn):
            assert not event.value and not terminate.value

    @precondition(lambda self: self.me)
    @rule(t=st.sampled_from([0.0, 0.5, 3.0] * 2 + [math.nan, math.inf]))
    def set_time(self, t):
        legal = self.phase in {EVENT, CONT} and math.isfinite(t)
        if self.expect(self.call(self.fn("SetTime"), ctypes.c_double(t)), legal,
                       f"{self.fn('SetTime')}({t})"):
            self.time = t

    @precondition(lambda self: self.me)
    @rule(h=st.sampled_from([0.001, 0.01]))
    def integrate_one_euler_step(self, h):
        """What an importer's integrator does in continuous-time mode (if in it)."""
        self.set_time(self.time + h)
        if self.phase == CONT:
            get, derivatives, put = (self.fn(k) for k in (
                "GetContinuousStates", "GetDerivatives", "SetContinuousStates"))
            x, dx = (ctypes.c_double * self.nx)(), (ctypes.c_double * self.nx)()
            self.expect(self.call(get, x, self.nx), True, get)
            self.expect(self.call(derivatives, dx, self.nx), True, derivatives)
            new = (ctypes.c_double * self.nx)(*[a + h * b for a, b in zip(x, dx, strict=True)])
            self.expect(self.call(put, new, self.nx), True, put)
            self.completed_integrator_step()

    @precondition(lambda self: self.me)
    @rule(change=st.sampled_from(["same", "move", "scale q"] * 2 + ["nan", "zero q", "nx"]))
    def set_continuous_states(self, change):
        legal_phase = self.phase == CONT
        current = (ctypes.c_double * self.nx)()
        if legal_phase:  # start from the FMU's own vector, so appended states stay valid
            get = self.fn("GetContinuousStates")
            self.expect(self.call(get, current, self.nx), True, get)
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
        fn = self.fn("SetContinuousStates")
        status = self.call(fn, (ctypes.c_double * self.nx)(*x),
                           self.nx - 1 if change == "nx" else self.nx)
        legal = legal_phase and change not in ("nan", "zero q", "nx")
        self.expect(status, legal, f"{fn}({change})")

    @precondition(lambda self: self.me)
    @rule(function=st.sampled_from(["GetDerivatives", "GetContinuousStates",
                                    "GetNominalsOfContinuousStates"]),
          n=st.sampled_from(["nx", "nx", 0, "nx + 1"]))
    def get_state_vector(self, function, n):
        n = {"nx": self.nx, "nx + 1": self.nx + 1}.get(n, n)
        values = (ctypes.c_double * (self.nx + 1))()
        fn = self.fn(function)
        status = self.call(fn, values, n)
        phases = {"GetDerivatives": {EVENT, CONT, TERMINATED, FAILED},
                  "GetContinuousStates": {INIT, EVENT, CONT, TERMINATED, FAILED},
                  "GetNominalsOfContinuousStates":
                      {INSTANTIATED, EVENT, CONT, TERMINATED, FAILED}}[function]
        if self.expect(status, self.phase in phases and n == self.nx, f"{fn}({n})"):
            assert all(math.isfinite(v) for v in values[:self.nx])

    @precondition(lambda self: self.me)
    @rule(ni=st.sampled_from([0, 0, 1]))
    def get_event_indicators(self, ni):
        values = (ctypes.c_double * 2)()
        legal = self.phase in {INIT, EVENT, CONT, TERMINATED, FAILED} and ni == 0
        fn = self.fn("GetEventIndicators")
        self.expect(self.call(fn, values, ni), legal, f"{fn}({ni})")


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
        import fmu2_fuzz

        fmu2_fuzz.Fmi2Calls.fmu_path = fmu_path
        run(fmu2_fuzz.Fmi2Calls, examples or 300, "fmi2")


if __name__ == "__main__":
    # As the module fmu_fuzz, the one the version's machines import, so that they count in
    # this OUTCOMES.
    import fmu_fuzz

    fmu_fuzz.main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else None)
