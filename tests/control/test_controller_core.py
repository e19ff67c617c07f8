"""The controller core in C (fmu_src/core/ctrl_core.c), without FMI, against quadfmu.control: the
same LQR gain from its own Riccati solve, and the same rotor speeds from both control laws."""

from __future__ import annotations

import math
from pathlib import Path

import ctrl_core_binding as cc
import numpy as np
import pytest

from quadfmu.control import LQR, CascadedPID, CruiseSpeeds, LQRWeights, Setpoint

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    return cc.build(tmp_path_factory.mktemp("ctrl"))


def _outputs(x):
    return dict(zip(cc.STATES, x, strict=True))


def test_core_includes_no_fmi():
    source = "".join((ROOT / "fmu_src" / "core" / f).read_text()
                     for f in ("ctrl_core.c", "ctrl_core.h"))
    assert "fmi2" not in source and "fmi3" not in source and '#include "fmi' not in source
    assert "malloc" not in source and "printf" not in source


@pytest.mark.parametrize("vehicle_set", ["paper", "os4", "crazyflie2"])
@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5])
def test_lqr_gain_matches_scipy_riccati(core, vehicle_set, psi):
    gain = cc.design(core, cc.params(vehicle_set), psi)
    ref = LQR(vehicle_set, setpoint=Setpoint(psi=psi))
    K = np.array([list(row) for row in gain.K])
    # The sign-function solve and scipy's Schur-vector solve agree to rounding: up to 7e-14 of
    # the largest gain was seen (crazyflie2); a wrong weight or sign moves entries by percent.
    assert np.max(np.abs(K - ref.K)) <= 1e-10 * np.max(np.abs(ref.K))
    assert np.allclose(gain.u0[:], ref.model.u0, rtol=1e-15, atol=0.0)  # the same arithmetic


def test_lqr_gain_follows_the_weights(core):
    """A tighter position weight gives the gain scipy gives for it (the weights reach Q)."""
    p = cc.params("paper", lqr_dev_X=0.05, lqr_dev_U2=20.0)
    gain = cc.design(core, p, 0.0)
    w = LQRWeights(position=(0.05, 0.1, 0.1), accelerations=(2.0, 20.0, 13.0, 1.6))
    ref = LQR("paper", weights=w)
    K = np.array([list(row) for row in gain.K])
    assert np.max(np.abs(K - ref.K)) <= 1e-10 * np.max(np.abs(ref.K))  # as above


def _states(rng, n, spread):
    scale = np.array([1, 1, 1, 0.3, 0.3, 3.0, 1, 1, 1, 2, 2, 2]) * spread
    return rng.normal(size=(n, 12)) * scale


@pytest.mark.parametrize("spread", [0.05, 1.0])
def test_lqr_rotor_speeds_match_quadfmu_control(core, spread):
    """Near hover inside the rotor limits, and far from it where yaw gives way and rotors clip."""
    rng = np.random.default_rng(13)
    ref = (0.3, -0.2, 1.0, 0.4)
    p = cc.params("paper")
    gain = cc.design(core, p, ref[3])
    py = LQR("paper", setpoint=Setpoint(*ref))
    saturated = 0
    hover = np.array([*ref[:3], 0, 0, ref[3], 0, 0, 0, 0, 0, 0])
    for x in hover + _states(rng, 200, spread):
        n, U, sat, _ = cc.evaluate(core, p, gain, cc.Memory(), 0.0, x, ref)
        before = py.saturated_steps
        expected = py(0.0, _outputs(x))
        saturated += sat
        assert sat == py.saturated_steps - before
        # Same law, same mixer, same order of operations: agreement to rounding (1e-12 rpm
        # seen); a flipped sign moves rotor speeds by tens of rpm.
        assert np.allclose(n, expected, rtol=0.0, atol=1e-9), (x, n, expected)
        assert np.allclose(U, py.last_controls, rtol=1e-12, atol=1e-12)
    assert (saturated > 50) == (spread > 0.5)  # the far states do exercise the limits


@pytest.mark.parametrize("vehicle_set", ["paper", "crazyflie2"])
def test_lqr_shapes_a_far_setpoint_as_quadfmu_control_does(core, vehicle_set):
    """Setpoints 2 to 40 m away in any direction, yaw errors of any size, non-default cruise
    speeds: the cut-back error and the turn to the measured yaw (ctrl_core.c lqr_error,
    LQR.error) give the same rotor speeds in C and Python."""
    rng = np.random.default_rng(29)
    cruise = CruiseSpeeds(horizontal=1.7, vertical=0.3)
    p = cc.params(vehicle_set, lqr_cruise_xy=cruise.horizontal, lqr_cruise_z=cruise.vertical)
    for _ in range(60):
        ref = (*rng.uniform(-20.0, 20.0, 3), rng.uniform(-3.0, 3.0))
        gain = cc.design(core, p, ref[3])
        py = LQR(vehicle_set, setpoint=Setpoint(*ref), cruise=cruise)
        x = _states(rng, 1, 0.05)[0]
        x[5] = rng.uniform(-3.0, 3.0)
        n, U, _, _ = cc.evaluate(core, p, gain, cc.Memory(), 0.0, x, ref)
        # The same arithmetic, up to the C and Python sin, cos and hypot (an ulp) and the two
        # Riccati solves (up to 7e-14 of the largest gain, crazyflie2); the mixer's large
        # 1/(4d) of crazyflie2 amplifies that to 5e-12 of a rotor speed (seen). A wrong turn
        # or cut moves speeds by percent.
        assert np.allclose(n, py(0.0, _outputs(x)), rtol=1e-10, atol=1e-9), (x, ref)
        assert np.allclose(U, py.last_controls, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("vehicle_set", ["paper", "crazyflie2"])
def test_pid_matches_quadfmu_control_over_a_sequence(core, vehicle_set):
    """A sequence of calls 10 ms apart, near the setpoint so that the integrators fill."""
    rng = np.random.default_rng(7)
    ref = (0.02, -0.01, 1.0, 0.3)
    p = cc.params(vehicle_set, mode=2)
    gain = cc.Gain()
    py = CascadedPID(vehicle_set, setpoint=Setpoint(*ref))
    memory = cc.Memory()
    hover = np.array([*ref[:3], 0, 0, ref[3], 0, 0, 0, 0, 0, 0])
    for k, dx in enumerate(_states(rng, 300, 0.02)):
        t = 0.01 * k
        x = hover + dx
        n, _, _, memory = cc.evaluate(core, p, gain, memory, t, x, ref)
        expected = py(t, _outputs(x))
        assert np.allclose(n, expected, rtol=0.0, atol=1e-9), (k, n, expected)  # as above
        assert np.allclose(memory.integral[:], py._integral, rtol=0.0, atol=1e-15)
    assert np.all(np.abs(py._integral) > 1e-3)  # the integrators did work


def test_wrap_angle_matches_reference(core):
    import ctypes

    from quadfmu.model.reference import wrap_angle

    core.ctrl_wrap_angle.restype = ctypes.c_double
    core.ctrl_wrap_angle.argtypes = [ctypes.c_double]
    for a in (0.0, math.pi, -math.pi, 3 * math.pi, -7.5, 7.5, 1e3, -1e-300):
        assert core.ctrl_wrap_angle(a) == float(wrap_angle(a)), a


def test_core_gives_the_same_bits_under_wine_as_on_linux(tmp_path):
    """QuadController.fmu's arithmetic on two C runtimes: ctrl_core.c built by zig for Windows
    and run under wine (tests/c/ctrl_harness.c), against gcc's Linux build, on 300 states
    and yaws: the LQR gains, rotor speeds, U and the PID's integrals bit for bit (its sin,
    cos, atan2 and hypot are quad_math.h's; the C runtimes' differ in the last bit)."""
    import shutil
    import subprocess

    from harness import require, run, windows_executable, wine_command, wine_env

    wine = wine_command()
    require(wine is not None, "wine", "apt-get install wine64")
    rng = np.random.default_rng(12)
    n = 300
    records = np.column_stack([
        rng.uniform(-math.pi, math.pi, n), rng.uniform(0, 10, n),  # psi of the design, t
        rng.uniform(-5, 5, (n, 3)), rng.uniform(-0.5, 0.5, (n, 2)),  # X Y Z, phi theta
        rng.uniform(-math.pi, math.pi, n), rng.uniform(-3, 3, (n, 3)),  # psi, velocities
        rng.uniform(-2, 2, (n, 3)), rng.uniform(-5, 5, (n, 3)),  # p q r, X Y Z ref
        rng.uniform(-math.pi, math.pi, n)])  # psi ref
    (tmp_path / "in.bin").write_bytes(bytes(cc.params("paper")) + records.astype("<f8").tobytes())
    source = ROOT / "tests" / "c" / "ctrl_harness.c"
    flags = [*cc.CFLAGS[:-2], "-I", str(ROOT / "fmu_src" / "core"), str(source),
             str(ROOT / "fmu_src" / "core" / "ctrl_core.c")]
    windows_executable(flags, tmp_path / "ctrl_harness.exe")
    subprocess.run([shutil.which("cc") or "gcc", *flags, "-o", str(tmp_path / "ctrl_harness"),
                    "-lm"], check=True, capture_output=True, text=True)
    out = run([*wine, str(tmp_path / "ctrl_harness.exe"), str(tmp_path / "in.bin"),
               str(tmp_path / "win.bin")],
              env=wine_env())
    assert out.returncode == 0, out.stderr[-2000:]
    out = run([str(tmp_path / "ctrl_harness"), str(tmp_path / "in.bin"),
               str(tmp_path / "linux.bin")])
    assert out.returncode == 0, out.stderr[-2000:]
    on_windows, on_linux = (np.fromfile(tmp_path / f, "<u8").reshape(n, -1)
                            for f in ("win.bin", "linux.bin"))
    assert on_linux.shape == (n, 52 + 2 * 11)
    np.testing.assert_array_equal(on_windows, on_linux)  # the bits, as integers
