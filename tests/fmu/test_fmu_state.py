"""FMU states (get, set, serialise) and independence of instances."""

from __future__ import annotations

import numpy as np
from fmu_driver import Slave

from quadfmu.fmu import PAPER_SET
from quadfmu.model import reference

NAMES = ["X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r",
         "qw", "qx", "qy", "qz"]


def rpm_of_step(k):
    """A manoeuvre that changes every step, so a state that lost an input would show."""
    return (3760 + 5 * np.sin(0.1 * k), 3759 + 3 * np.cos(0.07 * k), 3761.0,
            3760 - 4 * np.sin(0.05 * k))


def test_continuation_from_restored_state_is_bit_identical(fmu_path):
    s = Slave(fmu_path).initialize()
    s.run(1.0, 0.01, NAMES, rpm_of_step)
    state = s.fmu.getFMUstate()
    t_saved = s.time
    first = s.run(2.0, 0.01, NAMES, lambda k: rpm_of_step(k + 100))
    s.fmu.setFMUstate(state)
    s.time = t_saved
    again = s.run(2.0, 0.01, NAMES, lambda k: rpm_of_step(k + 100))
    assert first == again  # exact equality of every float
    s.fmu.freeFMUstate(state)
    s.free()


def test_continuation_from_deserialised_state_in_a_new_instance_is_bit_identical(fmu_path):
    s = Slave(fmu_path).initialize(formulation=2)
    s.run(1.0, 0.01, NAMES, rpm_of_step)
    state = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(state)
    t_saved = s.time
    s.set(n1=3765.0)
    first = s.run(2.0, 0.01, NAMES)

    other = Slave(fmu_path, instance_name="other")  # only instantiated
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.time = t_saved
    other.set(n1=3765.0)
    assert other.run(2.0, 0.01, NAMES) == first
    # The formulation travelled with the state.
    assert other.fmu.getInteger([other.vr("formulation")]) == [2]
    s.free()
    other.free()


def test_flight_continued_from_a_deserialised_state_is_the_reference_models_flight(fmu_path):
    # Equal runs (the tests above) would also be equal with a wrong integrator or wrong
    # physics; this continuation is compared with the independent numpy model flying the
    # whole manoeuvre, from a pose that rolls, pitches and yaws.
    initial = {"Z": 1.0, "phi": 0.1, "theta": -0.05, "Xdot": 0.4, "p": 0.2, "q": -0.1,
               "r": 0.3}
    s = Slave(fmu_path).initialize(**initial)
    s.run(1.0, 0.01, NAMES, rpm_of_step)
    blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    s.free()
    other = Slave(fmu_path, instance_name="other")
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    other.time = 1.0
    continued = other.run(2.0, 0.01, NAMES, lambda k: rpm_of_step(k + 100))
    other.free()
    ref = reference.simulate(np.array([rpm_of_step(k) for k in range(200)]),
                             reference.Parameters.from_toml(PAPER_SET), stop_time=2.0,
                             step=0.01, method="rk4", internal_step=1e-3, initial=initial)
    # Both are RK4 at 1 ms, in different attitude coordinates (quaternion, Euler angles);
    # seen 6e-14 apart over 2 s, and 1e-8 leaves room for other compilers. A state that lost
    # part of itself, or RK4 off its weights (1, 3, 3, 1: metres), is off by far more.
    for name in ("X", "Y", "Z", "Xdot", "Ydot", "Zdot", "p", "q", "r", "theta"):
        assert np.max(np.abs(np.array(continued[name]) - ref[name][100:])) < 1e-8, name
    for name in ("phi", "psi"):
        error = (np.array(continued[name]) - ref[name][100:] + np.pi) % (2 * np.pi) - np.pi
        assert np.max(np.abs(error)) < 1e-8, name
    assert np.ptp(continued["psi"]) > 0.2 and np.ptp(continued["X"]) > 0.3  # it flew


def test_state_restores_the_inputs_too(fmu_path):
    s = Slave(fmu_path).initialize(n2=3750.0)
    state = s.fmu.getFMUstate()
    s.set(n2=3700.0)
    s.fmu.setFMUstate(state)
    assert s.get("U2") == Slave(fmu_path, instance_name="b").initialize(n2=3750.0).get("U2")


def test_get_fmu_state_reuses_the_given_state(fmu_path):
    s = Slave(fmu_path).initialize()
    state = s.fmu.getFMUstate()
    s.step(0.5)
    before = state.value
    s.fmu.fmi2GetFMUstate(s.c, __import__("ctypes").byref(state))
    assert state.value == before  # overwritten in place, no new allocation
    z_late = s.get("Z")
    s.step(0.5)
    s.fmu.setFMUstate(state)
    assert s.get("Z") == z_late


def test_interleaved_instances_equal_instances_run_alone(fmu_path):
    alone_a = Slave(fmu_path, instance_name="a").initialize(n2=3759.0, n4=3761.0)
    ra = alone_a.run(2.0, 0.01, NAMES)
    alone_b = Slave(fmu_path, instance_name="b").initialize(n1=3759.0, n3=3761.0, formulation=2)
    rb = alone_b.run(2.0, 0.01, NAMES)

    a = Slave(fmu_path, instance_name="a2").initialize(n2=3759.0, n4=3761.0)
    b = Slave(fmu_path, instance_name="b2").initialize(n1=3759.0, n3=3761.0, formulation=2)
    ia = {n: [v] for n, v in zip(NAMES, a.getn(NAMES), strict=True)}
    ib = {n: [v] for n, v in zip(NAMES, b.getn(NAMES), strict=True)}
    for k in range(200):
        a.step(0.01, k * 0.01)
        b.step(0.01, k * 0.01)
        for n, v in zip(NAMES, a.getn(NAMES), strict=True):
            ia[n].append(v)
        for n, v in zip(NAMES, b.getn(NAMES), strict=True):
            ib[n].append(v)
    assert ia == ra and ib == rb
    for s in (alone_a, alone_b, a, b):
        s.free()


def test_reset_returns_to_start_values(fmu_path):
    s = Slave(fmu_path).initialize(n1=3700.0, Z=5.0)
    s.step(1.0)
    s.fmu.reset()
    s.initialize()
    assert s.get("Z") == 0.0 and s.get("U3") == 0.0


def test_start_values_set_the_initial_condition(fmu_path):
    s = Slave(fmu_path).initialize(X=1.0, Y=-2.0, Z=10.0, phi=0.1, theta=-0.2, psi=3.0,
                                   Xdot=1.0, Zdot=-0.5, r=0.3)
    x, y, z, phi, theta, psi, xd, zd, r = s.getn(
        ["X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Zdot", "r"])
    assert (x, y, z, r) == (1.0, -2.0, 10.0, 0.3)
    # The body formulation keeps v_B = R^T xi_dot and reports R v_B: a few ulps.
    assert abs(xd - 1.0) < 1e-15 and abs(zd + 0.5) < 1e-15
    # Euler -> quaternion -> Euler: a few ulps.
    assert abs(phi - 0.1) < 1e-14 and abs(theta + 0.2) < 1e-14 and abs(psi - 3.0) < 1e-14
    # The body-frame velocity is R^T xi_dot: its norm is that of xi_dot, to a few ulps.
    u, v, w = s.getn(["u", "v", "w"])
    assert abs(np.hypot(np.hypot(u, v), w) - np.hypot(1.0, 0.5)) < 1e-14
    qw, qx, qy, qz = s.getn(["qw", "qx", "qy", "qz"])
    # A unit quaternion from the half-angle sines and cosines: |q|^2 = 1 to a few ulps.
    assert abs(qw * qw + qx * qx + qy * qy + qz * qz - 1) < 1e-15 and qw >= 0


def test_last_successful_time_is_reported(fmu_path):
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    s = Slave(fmu_path).initialize(start_time=2.0)
    for k in range(7):
        s.step(0.1, 2.0 + k * 0.1)
    # The last step ends at 2.6 + 0.1 in floating point, an ulp or two from 2.7.
    assert abs(s.fmu.getRealStatus(fmi2LastSuccessfulTime) - 2.7) < 1e-12


def test_debug_logging_honours_categories(fmu_path):
    s = Slave(fmu_path, logging_on=False).initialize()
    s.raw_set_real(["n1"], [-1.0])
    # logging off: errors still reach the callback (as in the FMI reference FMUs), calls do not
    assert [c for _, c, _ in s.messages] == ["logStatusError"]
    assert "n1 = -1" in s.messages[0][2]
    s2 = Slave(fmu_path, instance_name="quiet", logging_on=False)
    s2.fmu.setDebugLogging(True, ["logStatusError"])
    s2.initialize()
    s2.raw_set_real(["n1"], [-1.0])
    assert [c for _, c, _ in s2.messages] == ["logStatusError"]  # no logCalls chatter
