"""Beyond the paper: rotor lag and limits, the X frame, drag, ground, wind and external
force and torque. Each extension is tested against an expectation derived by hand, and the
defaults against the paper's model itself, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_driver import Slave

from quadfmu import fmu as fmu_module
from quadfmu.model import parameters

PAPER = parameters.load("paper").values()
M, G, B, L = PAPER["m"], PAPER["g"], PAPER["b"], PAPER["l"]
W = math.pi / 30  # rad/s per rpm
POSE = ["X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r",
        "qw", "qx", "qy", "qz", "U1", "U2", "U3", "U4"]


@pytest.fixture(scope="module")
def paper_only_fmu(tmp_path_factory):
    """The same sources built with every extension compiled out (-DQUAD_PAPER_ONLY): the
    paper's model and nothing else."""
    return fmu_module.build(tmp_path_factory.mktemp("paper") / "Quadcopter.fmu",
                            extra_cflags=["-DQUAD_PAPER_ONLY"])


def thrust(n):
    return B * (n * W) ** 2


def hover_rpm():
    return math.sqrt(M * G / (4 * B)) / W


def fly(fmu_path, seconds, step=0.01, rpm=None, rpm_of_step=None, names=POSE, **start):
    s = Slave(fmu_path).initialize(**start)
    if rpm is not None:
        s.rpm(*rpm)
    rows = s.run(seconds, step, names, rpm_of_step)
    s.free()
    return {k: np.array(v) for k, v in rows.items()}


@pytest.mark.parametrize("formulation", [1, 2])
def test_defaults_reproduce_the_paper_model_bit_for_bit(fmu_path, paper_only_fmu, formulation):
    # The paper-only build uses eq. (14) as printed, the default build gyro_form 1: with
    # gyro_form = 2 every other default reproduces it exactly, and with 1 it differs (the
    # random rpm and p != 0 make Omega·p non-zero).
    rng = np.random.default_rng(formulation)
    rows = 3760 + rng.uniform(-20, 20, size=(300, 4))
    start = dict(formulation=formulation, Z=1.0, p=0.2, r=-0.3, Xdot=0.5)
    full = fly(fmu_path, 3.0, rpm_of_step=lambda k: rows[k], gyro_form=2, **start)
    base = fly(paper_only_fmu, 3.0, rpm_of_step=lambda k: rows[k], gyro_form=1, **start)
    for name in POSE:
        np.testing.assert_array_equal(full[name], base[name], err_msg=name)
    consistent = fly(fmu_path, 3.0, rpm_of_step=lambda k: rows[k], **start)
    assert not np.array_equal(consistent["q"], base["q"])


def test_rotor_lag_step_response_is_first_order(fmu_path):
    tau, n0, n1 = 0.05, 3760.0, 4000.0
    s = Slave(fmu_path).initialize(tau_rotor=tau, Z=10.0)
    s.rpm(n1, n1, n1, n1)
    t, actual = [], []
    for k in range(30):
        s.step(0.01, k * 0.01)
        t.append((k + 1) * 0.01)
        actual.append(s.get("n1_actual"))
    expected = n1 + (n0 - n1) * np.exp(-np.array(t) / tau)
    # RK4 at 1 ms on exp(-t/50 ms): relative error (h/tau)^4/120 per step, ~1e-9 rpm here.
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-6)
    # The thrust follows the actual speed, not the command: the same products summed in
    # another order, a few ulps of its ~11 N (the command's thrust is 0.8 N away).
    assert abs(s.get("U1") - 4 * thrust(actual[-1])) < 1e-12


def test_rotor_speed_limits_clip_the_command(fmu_path):
    s = Slave(fmu_path).initialize(n_max=3000.0, n_min=1000.0, Z=10.0)
    s.rpm(4000.0, 500.0, 3000.0, 2000.0)
    s.step(0.01)
    assert s.getn(["n1_actual", "n2_actual", "n3_actual", "n4_actual"]) == [
        3000.0, 1000.0, 3000.0, 2000.0]


def test_x_frame_mixer(fmu_path):
    n = (3765.0, 3758.0, 3761.0, 3756.0)
    s = Slave(fmu_path).initialize(configuration=2, n1=n[0], n2=n[1], n3=n[2], n4=n[3])
    w2 = [(k * W) ** 2 for k in n]
    arm = B * L / math.sqrt(2)
    # Rotor 1 front-left (+x, +y), 2 front-right (+x, -y), 3 back-right, 4 back-left:
    # roll = sum y_i f_i, pitch = -sum x_i f_i. Differences of squares of ~1.5e5 that cancel
    # to ~1e3: rounding of 1e-16 relative to the terms is ~1e-14 of the result; 1e-12 leaves
    # room. U1 is a sum of four positive terms: a few ulps.
    assert math.isclose(s.get("U2"), arm * (w2[0] - w2[1] - w2[2] + w2[3]), rel_tol=1e-12)
    assert math.isclose(s.get("U3"), arm * (-w2[0] - w2[1] + w2[2] + w2[3]), rel_tol=1e-12)
    assert math.isclose(s.get("U1"), B * sum(w2), rel_tol=1e-15)


def test_vehicle_rests_on_the_ground_below_hover_thrust(fmu_path):
    out = fly(fmu_path, 2.0, rpm=(3000.0,) * 4, ground=1)
    assert np.all(out["Z"] == 0.0) and np.all(out["Zdot"] == 0.0)


def test_vehicle_dropped_lands_and_stays(fmu_path):
    out = fly(fmu_path, 2.0, rpm=(0.0,) * 4, ground=1, Z=1.0)
    # Free fall from 1 m takes sqrt(2/g) = 0.45 s; from then on it rests.
    landed = out["Z"][100:]
    assert np.all(landed == 0.0) and np.all(out["Zdot"][100:] == 0.0)
    # Free fall is a parabola, which RK4 integrates exactly: rounding only (seen 8e-16 m).
    assert out["Z"][20] == pytest.approx(1.0 - 0.5 * G * 0.2**2, abs=1e-9)


def test_takeoff_from_the_ground_above_hover_thrust(fmu_path):
    n = 4000.0
    out = fly(fmu_path, 1.0, rpm=(n,) * 4, ground=1)
    a = 4 * thrust(n) / M - G
    t = np.arange(101) * 0.01
    # Constant acceleration from rest: RK4 integrates the parabola exactly, so only rounding
    # (1e-16 relative per operation, over 1000 sub-steps) separates the two; atol covers
    # the first point, Z = 0.
    np.testing.assert_allclose(out["Z"], 0.5 * a * t**2, rtol=1e-12, atol=1e-15)


def test_without_ground_the_vehicle_falls_through_z_0(fmu_path):
    out = fly(fmu_path, 1.0, rpm=(0.0,) * 4)
    # The parabola again, exact under RK4: rounding only (seen 7e-15 relative).
    assert out["Z"][-1] == pytest.approx(-0.5 * G, rel=1e-12)


def test_ground_effect_adds_the_cheeseman_bennett_thrust(fmu_path):
    radius = 0.127
    s = Slave(fmu_path).initialize(ground_effect_radius=radius, Z=radius)
    s.step(1e-3)
    k = 1 / (1 - (radius / (4 * radius)) ** 2)
    # Hover rpm at Z = r: the extra thrust lifts with g (k - 1); over 1 ms Zdot = a t. The
    # climb of 0.3 um in that ms lowers k by ~2e-6 relative, hence the tolerance.
    assert s.get("Zdot") == pytest.approx(G * (k - 1) * 1e-3, rel=1e-5)


def test_quadratic_drag_gives_the_terminal_velocity(fmu_path):
    c = 0.05
    out = fly(fmu_path, 30.0, step=0.05, rpm=(0.0,) * 4, drag_quad=c, names=["Zdot"])
    # m g = c v^2 when the fall is steady. v = v_t tanh(g t / v_t) is within 1e-18 of v_t
    # after 30 s, and RK4 keeps the fixed point exactly: rounding only (seen 5e-14).
    assert out["Zdot"][-1] == pytest.approx(-math.sqrt(M * G / c), rel=1e-9)


def test_linear_drag_gives_the_terminal_velocity(fmu_path):
    d = 0.5
    out = fly(fmu_path, 30.0, step=0.05, rpm=(0.0,) * 4, drag_lin=d, names=["Zdot"])
    # m g = d v; the exponential has decayed by exp(-d t / m) = exp(-15) = 3e-7, under the
    # 1e-6 (seen: 3.06e-7, that exponential itself).
    assert out["Zdot"][-1] == pytest.approx(-M * G / d, rel=1e-6)


def test_rotational_drag_gives_the_terminal_yaw_rate(fmu_path):
    d_rot = 0.002
    out = fly(fmu_path, 60.0, step=0.05, rpm=(3759.0, 3761.0, 3759.0, 3761.0),
              drag_rot=d_rot, names=["r", "U4"])
    # Izz r_dot = U4 - d_rot r: r = (U4 / d_rot)(1 - exp(-t d_rot / Izz)), time constant
    # Izz / d_rot = 15 s (p = q = 0 in case 4, so nothing else enters). RK4 at 1 ms on a
    # 15 s time constant errs by ~1e-17 per step: rounding only (seen 2.5e-15).
    terminal = out["U4"][-1] / d_rot
    assert out["r"][-1] == pytest.approx(terminal * (1 - math.exp(-60.0 * d_rot / PAPER["Izz"])),
                                         rel=1e-9)


def test_wind_drags_a_level_vehicle_to_the_wind_speed(fmu_path):
    s = Slave(fmu_path).initialize(drag_lin=0.5, formulation=2)
    s.set(wind_x_E=2.0)
    for k in range(600):
        s.step(0.05, k * 0.05)
    # Level hover: only drag acts horizontally, m vdot = d (wind - v), so
    # v = wind (1 - exp(-d t / m)); RK4 at 1 ms on a 2 s time constant: ~1e-14. The drag is
    # horizontal and the hover exact, so Z stays 0 but for rounding.
    assert s.get("Xdot") == pytest.approx(2.0 * (1 - math.exp(-0.5 * 30.0 / M)), rel=1e-9)
    assert abs(s.get("Z")) < 1e-9


def test_external_force_accelerates_as_f_over_m(fmu_path):
    s = Slave(fmu_path).initialize()
    s.set(Fx_E=1.0, Fz_E=-0.5)
    s.step(1.0)
    # Constant acceleration: a parabola, exact under RK4 (seen: one ulp).
    assert s.get("X") == pytest.approx(0.5 * (1.0 / M), rel=1e-12)
    assert s.get("Z") == pytest.approx(0.5 * (-0.5 / M), rel=1e-12)


def test_external_torque_spins_as_m_over_i(fmu_path):
    s = Slave(fmu_path).initialize()
    s.set(Mz_B=1e-3)
    s.step(2.0)
    # A linear ramp, exact under RK4; rounding of 2000 sub-steps (seen 5e-14 relative).
    assert s.get("r") == pytest.approx(1e-3 / PAPER["Izz"] * 2.0, rel=1e-12)


@pytest.mark.parametrize("name, value, words", [
    ("tau_rotor", -0.1, "tau_rotor = -0.1"),
    ("drag_quad", -1.0, "drag_quad = -1"),
    ("wind_x_E", math.nan, "wind_x_E = nan"),
    ("Fx_E", math.inf, "Fx_E = inf"),
])
def test_bad_extension_values_are_refused_by_name(fmu_path, name, value, words):
    s = Slave(fmu_path)
    assert s.raw_set_real([name], [value]) == 3
    assert words in s.errors()[0]


def test_rpm_limits_must_be_ordered(fmu_path):
    s = Slave(fmu_path)
    assert s.raw_initialize(n_min=4000.0, n_max=3000.0) == 3
    assert "n_min = 4000" in s.errors()[0] and "n_max = 3000" in s.errors()[0]


def test_a_controller_may_drive_the_disturbance_inputs_by_name(fmu_path):
    import quadfmu

    def push(t, outputs):
        return {"n1": 3760.0, "n2": 3760.0, "n3": 3760.0, "n4": 3760.0, "Fy_E": -2.0}

    result = quadfmu.simulate(push, stop_time=1.0, step=0.01)
    # -2 N on 1 kg from rest for 1 s: Y = a t^2 / 2 (level hover, nothing else acts), a
    # parabola that RK4 integrates exactly: rounding only (seen: one ulp).
    assert result["Y"][-1] == pytest.approx(-0.5 * 2.0 / M, rel=1e-12)


def test_a_controller_naming_an_unknown_input_is_told_the_closest(fmu_path):
    import quadfmu
    from quadfmu.errors import UnknownNameError

    def typo(t, outputs):
        return {"n1": 3760.0, "n2": 3760.0, "n3": 3760.0, "n4": 3760.0, "Fx": 1.0}

    with pytest.raises(UnknownNameError, match="'Fx_E'"):
        quadfmu.simulate(typo, stop_time=0.1, step=0.01)
