"""The README's promise, "never crashes and never outputs NaN", held by every FMU against the
breaks of issue 23 (docs/fmu-robustness.md): steps too long to count, FMU states patched to
what no setter would accept, values the model description allows that overflow the model,
reads after a refused initialisation. Each test asks the FMI 2.0 and 3.0 FMUs that share the
code (fmu_src/glue/fmu_glue.c) alike, through tests/support/fmu_any.py.
"""

from __future__ import annotations

import ctypes
import math
import random
import struct
import sys

import pytest
from fmu_any import Fmu, all_finite

from quadfmu.batch import run_batch
from quadfmu.errors import OptionError

FIXTURES = {"quad2": "fmu_path", "quad3": "fmu3_path", "ctrl2": "controller_fmu_path",
            "ctrl3": "controller_fmu3_path", "loop2": "closed_loop_fmu_path",
            "sens2": "sensors_fmu_path", "sens3": "sensors_fmu3_path",
            "est2": "estimator_fmu_path", "est3": "estimator_fmu3_path"}
STEPPING = ("quad2", "quad3", "loop2")  # the FMUs whose doStep takes RK4 sub-steps
# The FMUs whose doStep takes a sample per tick of a clock (QuadSensors: each sensor's).
SAMPLING = ("sens2", "sens3")
HOVER_RPM = 3760.0


def path_of(request, kind):
    return request.getfixturevalue(FIXTURES[kind])


# ---- a step the FMU cannot take ----------------------------------------------------------


@pytest.mark.parametrize("kind", STEPPING + SAMPLING)
def test_a_step_whose_sub_steps_no_long_can_count_is_refused_naming_it(request, kind):
    """H / internal_step past 2^63 once wrapped to one sub-step: doStep(0, 1e16) returned OK
    with Z = 8.9e16 m."""
    for H in (1e16, 1e19, 1e100, 1e300, sys.float_info.max):
        f = Fmu(path_of(request, kind))
        assert f.initialize()
        assert not f.step(H), H
        assert f"communicationStepSize = {H:g} s would need" in f.last_error()
        f.free()


def test_the_batch_refuses_a_step_of_more_sub_steps_than_the_fmu_takes():
    """The batch core shares the count (phys_substep_count); it is bounded before it."""
    with pytest.raises(OptionError, match="step = 1e[+]19 s would need"):
        run_batch(rpm=[HOVER_RPM] * 4, stop_time=1e19, step=1e19)


# ---- a value that is not a number ------------------------------------------------------


@pytest.mark.parametrize("kind", ["sens2", "sens3", "est2", "est3"])
def test_a_non_finite_input_of_the_sensors_or_estimator_is_refused_naming_it(request, kind):
    """Issue 25: NaN or an infinity on any input of QuadSensors or QuadEstimator (the truth,
    a measurement, gps_enabled) while stepping is refused with the variable and the value
    named; the instance reads no non-finite output after it."""
    f = ready(path_of(request, kind))
    saved = f.get_state()  # what the instance recovers from each refusal by
    inputs = f.reals(("input",))
    assert len(inputs) >= 10
    for name in inputs:
        for value in (math.nan, math.inf, -math.inf):
            assert not f.set(**{name: value}), (name, value)
            assert f"{name} = {value:g} is not a finite number" in f.last_error(), \
                f.last_error()
            ok, outputs = f.get(f.reals())
            assert not ok or all_finite(outputs), (name, value)
            assert f.set_state(saved), (name, value)
    f.free()


# ---- a restored FMU state is checked as a setter would check it ---------------------------


def snapshot_layout(md):
    """Offsets in a serialised FMU state (fmu_src/glue/fmu_glue.h, GlueSnapshot after 8 bytes of
    magic): reals by name, integers by name, and the continuous states' first byte."""
    table = [v for v in md.modelVariables if v.causality != "independent"]  # FMI 3.0's time
    reals = [v.name for v in table if v.type in ("Real", "Float64")]
    integers = [v.name for v in table if v.type in ("Integer", "Int32")]
    head = 8 + 40  # magic; fmu_type, phase, start_time, time, stop_time_defined, stop_time
    real_at = {n: head + 8 * i for i, n in enumerate(reals)}
    int_at = {n: head + 8 * len(reals) + 4 * i for i, n in enumerate(integers)}
    x_at = head + 8 * len(reals) + 4 * len(integers)
    return real_at, int_at, x_at + (-x_at % 8)


def state_names(f):
    """The snapshot's state vector as variables, in its order: the table's state.* and
    memory.* rows, after the held rotor speeds n1..n4 in the closed loop (its CL_RPM,
    fmu_src/QuadClosedLoop/fmu_model.h)."""
    rows = [n for n in f.reals(("local",)) if n.startswith(("state.", "memory."))]
    loop = "state.X" in rows and "n1" in f.reals(("output",))
    return (["n1", "n2", "n3", "n4"] if loop else []) + rows


def outside(v):
    """Values just outside a variable's declared range."""
    out = []
    if v.max is not None:
        out.append(float(v.max) * 2 + 1 if float(v.max) >= 0 else float(v.max) / 2)
    if v.min is not None:
        low = float(v.min)
        out.append(low if getattr(v, "minExclusive", False) else low - 1 - abs(low))
    return out


def ready(path, steps=2):
    """A co-simulation instance after initialisation and `steps` steps of 10 ms."""
    f = Fmu(path)
    assert f.initialize()
    for _ in range(steps):
        assert f.step(0.01)
    return f


def patched(blob, offset, fmt, value):
    data = bytearray(blob)
    struct.pack_into(fmt, data, offset, value)
    return bytes(data)


def patch_live_state(state, offset, fmt, value):
    """The same patch in an FMU state in memory (offset without the magic)."""
    address = state.value + offset - 8
    ctypes.memmove(address, struct.pack(fmt, value), struct.calcsize(fmt))


@pytest.mark.parametrize("kind", FIXTURES)
def test_a_state_with_a_value_outside_its_declared_range_is_refused_naming_it(request, kind):
    """Before: a serialised state with one parameter or input patched outside [min, max] was
    accepted (controller 263 of 302 patches, closed loop 246 of 340, quadcopter 91 of 158)."""
    f = ready(path_of(request, kind))
    good = f.get_state()
    blob = f.serialize(good)
    real_at, int_at, _ = snapshot_layout(f.md)
    tool_set = [v for v in f.md.modelVariables if v.causality in ("parameter", "input")]
    patches = 0
    for v in tool_set:
        fmt, at = ("<d", real_at) if v.name in real_at else ("<i", int_at)
        for value in outside(v):
            value = int(value) if fmt == "<i" else value
            if fmt == "<i" and not -2**31 <= value < 2**31:
                continue  # an Integer at the end of int32 (the sensors' seed): none outside
            ok, _ = f.deserialize(patched(blob, at[v.name], fmt, value))
            assert not ok, (v.name, value)
            assert f"the FMU state's {v.name} = " in f.last_error(), f.last_error()
            live = f.get_state()
            patch_live_state(live, at[v.name], fmt, value)
            assert not f.set_state(live), (v.name, value)
            assert f"the FMU state's {v.name} = " in f.last_error()
            patches += 1
    assert patches > 10
    # The good state still restores, and the instance flies on from it.
    assert f.set_state(good) and f.step(0.01)


@pytest.mark.parametrize("kind", FIXTURES)
def test_the_layout_the_patches_assume_is_the_fmus(request, kind):
    """Every real parameter and input, every integer and (quadcopter) the state vector are
    where snapshot_layout says: the patches above hit what they name."""
    f = ready(path_of(request, kind))
    blob = f.serialize(f.get_state())
    real_at, int_at, x_at = snapshot_layout(f.md)
    names = f.reals(("parameter", "input"))
    ok, values = f.get(names)
    assert ok and [struct.unpack_from("<d", blob, real_at[n])[0] for n in names] == values
    for v in f.md.modelVariables:
        if v.name in int_at and v.start is not None:  # not the estimator's counters
            assert struct.unpack_from("<i", blob, int_at[v.name])[0] == int(v.start)
    states = state_names(f)
    ok, x = f.get(states)
    assert ok and list(struct.unpack_from(f"<{len(states)}d", blob, x_at)) == x


@pytest.mark.parametrize("kind", ["quad2", "quad3", "loop2"])
def test_a_state_that_initialisation_would_refuse_is_refused(request, kind):
    """n_min > n_max restored gave U1 = inf; a quaternion component of -6e197 gave
    Xdot = -inf; a lag of 5e-324 s, inf derivatives."""
    f = ready(path_of(request, kind), steps=3)
    blob = f.serialize(f.get_state())
    real_at, _, x_at = snapshot_layout(f.md)
    qz = x_at + 8 * state_names(f).index("state.qz")
    for patches, words in [
        ({real_at["n_min"]: 5e4, real_at["n_max"]: 1e4}, "rotor speed limits are reversed"),
        ({real_at["tau_rotor"]: 5e-324}, "tau_rotor = 4.94066e-324 s"),
        ({qz: -6e197}, "attitude quaternion"),
    ]:
        data = blob
        for offset, value in patches.items():
            data = patched(data, offset, "<d", value)
        ok, _ = f.deserialize(data)
        assert not ok, words
        assert words in f.last_error()


def test_a_model_exchange_state_with_a_bad_value_is_refused(fmu_path, fmu3_path):
    """Model Exchange: m = 0, inertias of 1e300, a denormal tau_rotor restored gave inf or NaN
    derivatives."""
    for path in (fmu_path, fmu3_path):
        f = Fmu(path, "ModelExchange")
        assert f.initialize()
        blob = f.serialize(f.get_state())
        real_at, _, _ = snapshot_layout(f.md)
        for name, value in [("m", 0.0), ("Ixx", 1e300), ("tau_rotor", 5e-324), ("Mx_B", 1e300)]:
            ok, _ = f.deserialize(patched(blob, real_at[name], "<d", value))
            assert not ok and name in f.last_error(), (name, f.last_error())
        ok, state = f.deserialize(blob)
        assert ok and f.set_state(state)
        ok, dx = f.derivatives()
        assert ok and all_finite(dx)


def test_controller_b_zeroed_in_a_state_before_initialisation_is_refused(controller_fmu_path):
    """b = 1.25e-5 set, serialised, 0 written at its bytes: both calls were OK, then n1..n4
    read NaN."""
    f = Fmu(controller_fmu_path)
    assert f.enter_initialization(b=1.25e-5)
    blob = f.serialize(f.get_state())
    real_at, _, _ = snapshot_layout(f.md)
    ok, _ = f.deserialize(patched(blob, real_at["b"], "<d", 0.0))
    assert not ok and "the FMU state's b = 0 is out of range" in f.last_error()


# ---- values the model description allows must be finite in the model ---------------------


@pytest.mark.parametrize("kind, name, value", [
    ("quad2", "b", sys.float_info.max), ("quad3", "d", sys.float_info.max),
    ("loop2", "d", sys.float_info.max), ("quad3", "l", 1e300),
    ("quad2", "Jtp", 1e300), ("quad2", "drag_quad", 1e300), ("quad3", "Mx_B", 1e308),
    ("quad2", "Fx_E", 1e300), ("ctrl2", "l", 5e-324), ("ctrl3", "l", 5e-324),
    ("ctrl2", "b", 5e-324), ("loop2", "g", sys.float_info.max),
])
def test_a_value_the_model_cannot_honour_is_out_of_the_declared_range(request, kind, name, value):
    """Each of these was accepted and gave inf or NaN outputs or derivatives with OK."""
    f = Fmu(path_of(request, kind))
    assert not f.set(**{name: value})
    assert f"{name} = " in f.last_error() and "out of range" in f.last_error()


def random_inside(v, rng):
    """A value inside a Real variable's declared range, log-uniform (down to 1e-300 from a
    bound of 0) over a positive one, an open end taken as 1e300: the description allows any
    finite value there."""
    low = float(v.min) if v.min is not None else -1e300
    high = float(v.max) if v.max is not None else 1e300
    if rng.random() < 0.1:
        # A bound of 0 may be exclusive (m), which modelDescription.xml cannot say.
        return high if rng.random() < 0.5 or low == 0 else low
    if low >= 0 and high > 0:
        bottom = math.log10(low) if low > 0 else -300.0
        return 10 ** rng.uniform(bottom, math.log10(high))
    return rng.uniform(low, high)


def random_set(f, rng):
    values = {}
    for v in f.md.modelVariables:
        if v.causality in ("parameter", "input") and v.type in ("Real", "Float64") \
                and v.name != "internal_step":
            values[v.name] = random_inside(v, rng)
    if "n_min" in values:  # the pair and the hole that initialisation refuses (model.toml)
        values["n_min"], values["n_max"] = sorted((values["n_min"], values["n_max"]))
        if 0 < values["tau_rotor"] < 1e-6:
            values["tau_rotor"] = 0.0
    return values


@pytest.mark.parametrize("kind", ["quad2", "quad3"])
def test_a_mass_whose_accelerations_overflow_is_refused_at_initialisation(request, kind):
    """m = 5e-324 (m has an open minimum of 0) gave der(state.V3) = inf with OK."""
    f = Fmu(path_of(request, kind), "ModelExchange")
    assert f.enter_initialization(m=5e-324)
    assert not f.exit_initialization()
    assert "is not finite" in f.last_error() and "der(state." in f.last_error()


@pytest.mark.parametrize("kind", ["quad2", "quad3"])
def test_random_parameter_sets_inside_the_ranges_give_finite_derivatives(request, kind):
    """Before: 23 of 150 random sets inside the declared ranges gave non-finite derivatives
    with OK. Now each initialises to finite values, or only a mass too small for its thrust
    is refused at initialisation, naming the value."""
    rng = random.Random(23)
    for _ in range(150):
        f = Fmu(path_of(request, kind), "ModelExchange")
        values = random_set(f, rng)
        if not f.initialize(**values):
            assert values["m"] < 1e-200 and "is not finite" in f.last_error(), values
            f.free()
            continue
        ok, dx = f.derivatives()
        assert ok and all_finite(dx), (values, dx)
        ok, outputs = f.get(f.reals())
        assert ok and all_finite(outputs), values
        f.free()


@pytest.mark.parametrize("kind", ["ctrl2", "ctrl3", "loop2", "sens2", "sens3", "est2", "est3"])
def test_random_sets_either_initialise_to_finite_outputs_or_are_refused(request, kind):
    """The controller's design may refuse a set (no LQR gain): it says so; it never gives a
    non-finite output with OK."""
    rng = random.Random(28)
    refused = 0
    for _ in range(150):
        f = Fmu(path_of(request, kind))
        values = random_set(f, rng)
        names = f.reals()
        if not f.initialize(**values):
            refused += 1
            assert f.last_error()
            ok, outputs = f.get(names)
            assert not ok or all_finite(outputs)
        else:
            ok, outputs = f.get(names)
            assert ok and all_finite(outputs), values
            ok = f.step(0.01)
            ok, outputs = f.get(names)
            assert not ok or all_finite(outputs)
        f.free()
    assert refused < 150


def test_a_non_finite_derivative_or_output_is_an_error_naming_it(fmu_path, fmu3_path):
    """Model Exchange: finite states whose velocity overflows in the rotation (V1 = 1e296
    once came from Fx_E = 1e300 and one Euler step) gave NaN derivatives with OK."""
    for path in (fmu_path, fmu3_path):
        f = Fmu(path, "ModelExchange")
        assert f.initialize(psi=0.7)
        x = f.states()
        x[3] = x[4] = 1.7e308  # state.V1, state.V2 in the body frame: R v_B overflows
        assert f.set_states(x)
        ok, _ = f.derivatives()
        assert not ok and "the derivative of state." in f.last_error(), f.last_error()
        ok, _ = f.get(["Xdot", "Ydot"])  # psi = 0.7: Ydot = sin(psi) V1 + cos(psi) V2 = inf
        assert not ok and "Ydot = inf is not finite" in f.last_error(), f.last_error()


# ---- reads after a refused initialisation ---------------------------------------------------


@pytest.mark.parametrize("values", [{"d": 0.0}, {"b": 0.0}, {"b": 5e-324}])
def test_reads_after_a_refused_initialisation_are_errors_or_finite(closed_loop_fmu_path,
                                                                   values):
    """Exit refused ("the initial state is not finite"), then n1..n4 and U1..U4 read NaN with
    OK."""
    f = Fmu(closed_loop_fmu_path)
    assert f.enter_initialization(**values)
    assert not f.exit_initialization()
    for name in ("n1", "n2", "n3", "n4", "U1", "U2", "U3", "U4", "X", "Z"):
        ok, value = f.get([name])
        assert not ok or all_finite(value), (name, value)
