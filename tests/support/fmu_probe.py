"""Runs one bad-input scenario against the FMU and prints what happened as JSON.

    python tests/support/fmu_probe.py dist/Quadcopter.fmu negative_rpm

Run in a subprocess by tests/fmu/test_fmu_bad_input.py, so that a crash of the FMU is seen as
a failed test rather than taking the test run down. Each scenario makes one bad call; the
harness then checks that every output is still finite and that restoring the FMU state
saved before the bad call lets the simulation go on exactly as if nothing had happened.
"""

from __future__ import annotations

import ctypes
import json
import math
import sys

from fmu_driver import Slave

STEP = 0.01


def set_real(name, value):
    return lambda s: s.raw_set_real([name], [value])


def set_integer(name, value):
    def call(s):
        vrs = (ctypes.c_uint * 1)(s.vr(name))
        vals = (ctypes.c_int * 1)(value)
        return s.raw("fmi2SetInteger", s.c, vrs, 1, vals)
    return call


def get_unknown_vr(s):
    vrs = (ctypes.c_uint * 1)(9999)
    vals = (ctypes.c_double * 1)()
    return s.raw("fmi2GetReal", s.c, vrs, 1, vals)


def set_unknown_vr(s):
    vrs = (ctypes.c_uint * 1)(9999)
    vals = (ctypes.c_double * 1)(1.0)
    return s.raw("fmi2SetReal", s.c, vrs, 1, vals)


def get_real_null_vr(s):
    vals = (ctypes.c_double * 1)()
    return s.raw("fmi2GetReal", s.c, None, 1, vals)


def get_real_null_value(s):
    vrs = (ctypes.c_uint * 1)(s.vr("X"))
    return s.raw("fmi2GetReal", s.c, vrs, 1, None)


def do_step_null_instance(s):
    return s.raw("fmi2DoStep", None, ctypes.c_double(s.time), ctypes.c_double(STEP), 1)


def do_step(t_offset=0.0, h=STEP):
    return lambda s: s.raw_do_step(s.time + t_offset, h)


def get_state_null(s):
    return s.raw("fmi2GetFMUstate", s.c, None)


def deserialize_garbage(s):
    data = (ctypes.c_char * 64)(*([7] * 64))
    state = ctypes.c_void_p()
    return s.raw("fmi2DeSerializeFMUstate", s.c, data, 64, ctypes.byref(state))


def deserialize_corrupt(s):
    """A real serialised state with its phase field overwritten."""
    state = s.fmu.getFMUstate()
    blob = bytearray(s.fmu.serializeFMUstate(state))
    s.fmu.freeFMUstate(state)
    blob[8:12] = (12345).to_bytes(4, "little")
    data = (ctypes.c_char * len(blob)).from_buffer(blob)
    out = ctypes.c_void_p()
    return s.raw("fmi2DeSerializeFMUstate", s.c, data, len(blob), ctypes.byref(out))


def unknown_log_category(s):
    cats = (ctypes.c_char_p * 1)(b"logNoSuchThing")
    return s.raw("fmi2SetDebugLogging", s.c, 1, 1, cats)


def setup_experiment_after_init(s):
    return s.raw("fmi2SetupExperiment", s.c, 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0,
                 ctypes.c_double(0.0))


def exit_init_without_enter(s):
    return s.raw("fmi2ExitInitializationMode", s.c)


def terminate_before_init(s):
    return s.raw("fmi2Terminate", s.c)


def directional_derivative(s):
    return s.raw("fmi2GetDirectionalDerivative", s.c, None, 0, None, 0, None, None)


# name -> (phase the bad call is made in, extra start values, the call)
SCENARIOS = {
    "nan_rpm": ("step", {}, set_real("n1", math.nan)),
    "infinite_rpm": ("step", {}, set_real("n2", math.inf)),
    "negative_rpm": ("step", {}, set_real("n3", -1.0)),
    "rpm_above_range": ("step", {}, set_real("n4", 2e5)),
    "nan_rpm_before_init": ("instantiated", {}, set_real("n1", math.nan)),
    "zero_mass": ("instantiated", {}, set_real("m", 0.0)),
    "negative_mass": ("instantiated", {}, set_real("m", -1.0)),
    "nan_mass": ("instantiated", {}, set_real("m", math.nan)),
    "zero_inertia": ("instantiated", {}, set_real("Ixx", 0.0)),
    "negative_inertia": ("instantiated", {}, set_real("Izz", -0.01)),
    "infinite_arm": ("instantiated", {}, set_real("l", math.inf)),
    "negative_gravity": ("instantiated", {}, set_real("g", -9.81)),
    "zero_internal_step": ("instantiated", {}, set_real("internal_step", 0.0)),
    "negative_internal_step": ("instantiated", {}, set_real("internal_step", -1e-3)),
    "nan_initial_position": ("instantiated", {}, set_real("Z", math.nan)),
    "unknown_formulation": ("instantiated", {}, set_integer("formulation", 3)),
    "parameter_after_init": ("step", {}, set_real("m", 2.0)),
    "start_value_after_init": ("step", {}, set_real("X", 1.0)),
    "calculated_output": ("step", {}, set_real("U1", 1.0)),
    "unknown_vr_get": ("step", {}, get_unknown_vr),
    "unknown_vr_set": ("step", {}, set_unknown_vr),
    "null_vr": ("step", {}, get_real_null_vr),
    "null_value": ("step", {}, get_real_null_value),
    "null_instance": ("step", {}, do_step_null_instance),
    "null_state_pointer": ("step", {}, get_state_null),
    "do_step_before_init": ("instantiated", {}, do_step()),
    "do_step_wrong_time": ("step", {}, do_step(t_offset=0.5)),
    "do_step_zero": ("step", {}, do_step(h=0.0)),
    "do_step_negative": ("step", {}, do_step(h=-0.01)),
    "do_step_nan": ("step", {}, do_step(h=math.nan)),
    # 1e9 sub-steps asked for in one doStep; the internal step no shorter than that needs,
    # since the probe also flies 21 ordinary steps with it (2e5 sub-steps each here).
    "do_step_too_many_substeps": ("step", {"internal_step": 5e-8}, do_step(h=50.0)),
    # Legal values whose motion overflows a double within one long doStep: climbing into a
    # quadratic drag whose time constant (1/33 s) RK4 at 1 s cannot follow (at the 10 ms of
    # the steps after it, it can).
    "state_blows_up": ("step", {"drag_quad": 1.0, "internal_step": 1.0, "n1": 2e4, "n2": 2e4,
                                "n3": 2e4, "n4": 2e4}, do_step(h=1e4)),
    "deserialize_garbage": ("step", {}, deserialize_garbage),
    "deserialize_corrupt": ("step", {}, deserialize_corrupt),
    "unknown_log_category": ("step", {}, unknown_log_category),
    "setup_experiment_after_init": ("step", {}, setup_experiment_after_init),
    "exit_init_without_enter": ("instantiated", {}, exit_init_without_enter),
    "terminate_before_init": ("instantiated", {}, terminate_before_init),
    "directional_derivative": ("step", {}, directional_derivative),
}

OUTPUTS = ["X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r",
           "u", "v", "w", "qw", "qx", "qy", "qz", "U1", "U2", "U3", "U4"]
RPM = dict(n1=3759.0, n2=3761.0, n3=3762.0, n4=3758.0)


def continue_and_read(s, steps=20):
    for _ in range(steps):
        s.step(STEP)
    return s.getn(OUTPUTS)


def run(fmu_path, name):
    phase, extra, call = SCENARIOS[name]
    s = Slave(fmu_path)
    report = {"scenario": name}
    if phase == "instantiated":
        saved = s.fmu.getFMUstate()
        report["status"] = int(call(s))
        s.fmu.setFMUstate(saved)
        s.initialize(**{**RPM, **extra})
        s.step(STEP)
    else:
        s.initialize(**{**RPM, **extra})
        s.step(STEP)
        saved = s.fmu.getFMUstate()
        report["status"] = int(call(s))
        status, values = s.raw_get_real(OUTPUTS)
        report["outputs_readable"] = status == 0
        report["outputs_finite"] = all(math.isfinite(v) for v in values)
        s.fmu.setFMUstate(saved)
    report["messages"] = [m for _, _, m in s.messages if m]
    report["errors"] = s.errors()
    after = continue_and_read(s)

    clean = Slave(fmu_path, instance_name="clean")
    clean.initialize(**{**RPM, **extra})
    clean.step(STEP)
    report["continued_equal"] = after == continue_and_read(clean)
    report["after_finite"] = all(math.isfinite(v) for v in after)
    s.free()
    clean.free()
    return report


if __name__ == "__main__":
    print(json.dumps(run(sys.argv[1], sys.argv[2])))
