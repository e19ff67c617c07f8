"""quadfmu.control: the mixer inverse, the LQR and the cascaded PID closing the loop around
the FMU through quadfmu.simulate's callable input, the same loop around the reference
model, and the examples as a user runs them."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

import quadfmu
from quadfmu.control import (
    LQR,
    CascadedPID,
    Setpoint,
    closed_loop_reference,
    controls_from_omega_squared,
    layout_of,
    limit_yaw,
    measured_state,
    omega_squared_from_controls,
    rpm_from_controls,
)
from quadfmu.errors import OptionError
from quadfmu.model import reference
from quadfmu.model.vehicle import vehicle

PAPER = vehicle("paper")
HOVER_RPM = 3760.0  # the paper set's hover speed (Table 1, case 1)
MAX_RPM = math.sqrt(2.0) * HOVER_RPM  # the controllers' default rotor limit
HOVER = Setpoint(Z=1.0)  # 1 m up: still clear of the ground once the FMU has one
STEP = 0.01  # s, the communication step the controllers are designed for
EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.py"))


def _fly(controller, setpoint, initial, stop_time):
    """A closed-loop FMU run from the setpoint's position plus `initial`."""
    controller.setpoint = setpoint
    controller.reset()
    start = {"X": setpoint.X, "Y": setpoint.Y, "Z": setpoint.Z, "psi": setpoint.psi}
    start.update(initial)
    return quadfmu.simulate(controller, stop_time=stop_time, step=STEP, initial=start)


def _position_error(columns, setpoint):
    return np.linalg.norm(
        np.column_stack([columns[n] for n in ("X", "Y", "Z")]) - setpoint.position, axis=1)


def _back_within(columns, time, setpoint, tolerance):
    """The first time from which the position stays within `tolerance` of the setpoint to
    the end of the run (inf if it is outside at the end)."""
    error = _position_error(columns, setpoint)
    outside = np.flatnonzero(error > tolerance)
    if len(outside) == 0:
        return float(time[0])
    if outside[-1] == len(error) - 1:
        return math.inf
    return float(time[outside[-1] + 1])


def _assert_sane(result, controller):
    for name in result.names:
        assert np.all(np.isfinite(result[name])), name
    rpm = np.column_stack([result[n] for n in ("n1", "n2", "n3", "n4")])
    # Rotor speeds inside the controller's limits; 1e-9 rpm is rounding of sqrt and π/30.
    assert rpm.min() >= 0.0 and rpm.max() <= controller.max_rpm + 1e-9


# ---- the mixer -----------------------------------------------------------------------------


def test_mixer_inverse_reproduces_the_controls():
    rng = np.random.default_rng(7)
    rpm = rng.uniform(500.0, 5000.0, (200, 4))
    U = np.stack(reference.controls(reference.omega_from_rpm(rpm), PAPER), axis=-1)
    back = rpm_from_controls(U, PAPER, max_rpm=1e5)
    # A 4x4 solve, a square root and π/30: a few ulps of ω² (1e-16 relative), which the
    # small differences U2..U4 of large squares raise to about 1e-12 relative.
    np.testing.assert_allclose(back, rpm, rtol=1e-10)
    again = np.stack(reference.controls(reference.omega_from_rpm(back), PAPER), axis=-1)
    np.testing.assert_allclose(again, U, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("layout", ["+", "X"])
def test_mixer_of_each_layout_and_its_inverse_undo_each_other(layout):
    rng = np.random.default_rng(11)
    omega_sq = (rng.uniform(500.0, 5000.0, (200, 4)) * math.pi / 30) ** 2
    U = controls_from_omega_squared(omega_sq, PAPER, layout=layout)
    back = omega_squared_from_controls(U, PAPER, layout=layout)
    # Sums and differences of four terms of ~1e5 rad²/s²: rounding of a few ulps of them.
    np.testing.assert_allclose(back, omega_sq, rtol=1e-12)
    U_rng = np.column_stack([rng.uniform(0.0, 20.0, 200), rng.uniform(-0.1, 0.1, (200, 3))])
    np.testing.assert_allclose(
        controls_from_omega_squared(omega_squared_from_controls(U_rng, PAPER, layout=layout),
                                    PAPER, layout=layout), U_rng, rtol=1e-9, atol=1e-15)


def test_x_layout_differs_from_plus_and_plus_is_the_papers_mixer():
    omega_sq = (np.array([3765.0, 3758.0, 3761.0, 3756.0]) * math.pi / 30) ** 2
    plus = controls_from_omega_squared(omega_sq, PAPER, layout="+")
    np.testing.assert_allclose(
        plus, reference.controls(np.sqrt(omega_sq), PAPER), rtol=1e-12, atol=1e-18)
    x = controls_from_omega_squared(omega_sq, PAPER, layout="X")
    # The same thrust and yaw torque, other roll and pitch torques.
    assert x[0] == plus[0] and x[3] == plus[3]
    assert abs(x[1] - plus[1]) > 1e-3 * abs(plus[1])
    U = np.array([PAPER.m * PAPER.g, 0.02, 0.0, 0.0])  # a pure roll torque
    # '+' rolls with rotors 2 and 4 alone; 'X' with all four, 1 and 4 against 2 and 3.
    dp = omega_squared_from_controls(U, PAPER, layout="+") - PAPER.m * PAPER.g / (4 * PAPER.b)
    dx = omega_squared_from_controls(U, PAPER, layout="X") - PAPER.m * PAPER.g / (4 * PAPER.b)
    assert abs(dp[0]) < 1e-9 * abs(dp[1]) and dp[1] < 0 < dp[3]
    assert dx[0] > 0 and dx[3] > 0 and dx[1] < 0 and dx[2] < 0


def test_x_layout_inverse_gives_the_fmus_own_controls(fmu_path):
    U = np.array([PAPER.m * PAPER.g * 1.01, 0.01, -0.008, 0.002])
    rpm = rpm_from_controls(U, PAPER, layout="X", max_rpm=1e5)
    result = quadfmu.simulate(tuple(float(n) for n in rpm), stop_time=0.01,
                              parameters={"configuration": 2}, fmu=fmu_path)
    got = np.array([result[n][-1] for n in ("U1", "U2", "U3", "U4")])
    # The FMU's phys_mix of the speeds: U back to the rounding of sqrt, π/30 and the square.
    np.testing.assert_allclose(got, U, rtol=1e-9)
    plus = rpm_from_controls(U, PAPER, layout="+", max_rpm=1e5)
    result = quadfmu.simulate(tuple(float(n) for n in plus), stop_time=0.01,
                              parameters={"configuration": 2}, fmu=fmu_path)
    assert abs(result["U2"][-1] - U[1]) > 1e-3  # the '+' inverse is wrong for 'X'


def test_layout_names_the_bad_value():
    assert layout_of(1) == "+" and layout_of(2) == "X"
    with pytest.raises(OptionError, match="configuration must be 1 .* not 3"):
        layout_of(3)
    with pytest.raises(OptionError, match="layout must be '\\+' or 'X', not 'x'"):
        omega_squared_from_controls([1.0, 0.0, 0.0, 0.0], PAPER, layout="x")


def test_mixer_clips_rotor_speeds_to_zero_and_the_limit():
    m, g = PAPER.m, PAPER.g
    # A pitch torque larger than hover thrust can give would need ω1² < 0.
    rpm = rpm_from_controls([m * g, 0.0, 2.0, 0.0], PAPER)
    assert rpm[0] == 0.0 and rpm[2] == pytest.approx(MAX_RPM, rel=1e-12)
    rpm = rpm_from_controls([10 * m * g, 0.0, 0.0, 0.0], PAPER)
    np.testing.assert_allclose(rpm, MAX_RPM, rtol=1e-12)  # √2·hover: thrust-to-weight 2


def test_yaw_gives_way_first_and_keeps_thrust_roll_and_pitch():
    U = np.array([PAPER.m * PAPER.g, 0.05, -0.03, 1.0])  # 1 N.m of yaw is out of reach
    limited = limit_yaw(U, PAPER)
    rpm = rpm_from_controls(limited, PAPER)
    got = np.array(reference.controls(reference.omega_from_rpm(rpm), PAPER))
    # Thrust, roll and pitch are met exactly (to the mixer's rounding, 1e-12 relative).
    np.testing.assert_allclose(got[:3], U[:3], rtol=1e-10, atol=1e-12)
    assert 0.0 < got[3] < U[3]  # yaw as much as the rotors allow, in the asked direction
    assert rpm.min() == pytest.approx(0.0, abs=1e-6) or rpm.max() == pytest.approx(MAX_RPM)
    reachable = np.array([PAPER.m * PAPER.g, 0.05, -0.03, 0.01])
    np.testing.assert_array_equal(limit_yaw(reachable, PAPER), reachable)


# ---- LQR around the FMU --------------------------------------------------------------------


@pytest.fixture(scope="module")
def lqr():
    return LQR("paper", setpoint=HOVER)


@pytest.mark.parametrize("kick", [
    {"Xdot": 0.5}, {"Ydot": -0.5}, {"phi": math.radians(10.0)}, {"theta": math.radians(-10.0)},
])
def test_lqr_returns_to_hover_after_a_kick(lqr, kick):
    result = _fly(lqr, HOVER, kick, stop_time=6.0)
    _assert_sane(result, lqr)
    # Issue 7: back within 1 cm of the hover point within 5 s (measured: 0.9 s), and it
    # stays there to the end of the run.
    assert _back_within(result, result.time, HOVER, 0.01) <= 5.0
    assert lqr.saturated_steps == 0  # the LQR's weights keep it inside the rotor limits
    # Far from a cliff-edge: the largest excursion is 11 cm for 0.5 m/s (3.2 cm is the
    # 0.5 m/s ballistic distance of one closed-loop time constant, 0.59 s; ±50 % slack).
    assert _position_error(result, HOVER).max() < 0.15


def test_lqr_holds_a_yawed_setpoint_across_the_wrap_of_psi(lqr):
    setpoint = Setpoint(X=1.0, Y=-2.0, Z=3.0, psi=2.5)
    # From psi = -3.0 the short way to 2.5 is -0.78 rad, down through ±π, not +5.5 rad.
    result = _fly(lqr, setpoint, {"psi": -3.0, "Xdot": 0.5}, stop_time=6.0)
    _assert_sane(result, lqr)
    assert _back_within(result, result.time, setpoint, 0.01) <= 5.0
    psi = np.unwrap(result["psi"])
    short_way = -3.0 + reference.wrap_angle(2.5 - -3.0)
    assert psi.max() < -3.0 + 1e-9  # never a step the long way (rounding aside)
    assert psi.min() > short_way - 0.1  # overshoot past the target: measured 0.04 rad
    # The yaw error decays to 4e-5 rad by 6 s; 1e-3 rad catches a yaw loop that stalls.
    assert abs(psi[-1] - short_way) < 1e-3


def test_lqr_closed_loop_is_stable_when_sampled_at_the_communication_step(lqr):
    # The FMU holds the rotor speeds over each 10 ms step: the loop that really runs is
    # the zero-order-hold discretisation of (A, B) with u_k = -K·x_k.
    A, B, K = lqr.model.A, lqr.model.B, lqr.K
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((4, 16))]]) * STEP)
    Ad, Bd = M[:12, :12], M[:12, 12:]
    radius = np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K)))
    continuous = np.max(np.linalg.eigvals(A - B @ K).real)
    assert continuous < 0.0
    # Sampling barely moves the poles (|z| = e^(s·h) = 0.983 for the slowest, s = -1.69):
    # the continuous design holds at 100 Hz with a wide margin.
    assert radius == pytest.approx(math.exp(continuous * STEP), abs=1e-3)


def test_lqr_returns_within_1cm_after_a_1n_gust_through_the_fmus_force_input(fmu_path):
    # Issue 7's gust test on the FMU: 1 N along X_E for 0.5 s through the input Fx_E, which
    # the controller callable returns next to the rotor speeds.
    controller = LQR("paper", setpoint=HOVER)

    def rotors_and_gust(t, outputs):
        n = controller(t, outputs)
        fx = 1.0 if t < 0.5 - 1e-9 else 0.0
        return {"n1": n[0], "n2": n[1], "n3": n[2], "n4": n[3], "Fx_E": fx}

    result = quadfmu.simulate(rotors_and_gust, stop_time=6.0, step=STEP,
                              initial={"Z": HOVER.Z})
    run = {name: result[name] for name in ("X", "Y", "Z")}
    back = _back_within(run, result.time, HOVER, 0.01)
    assert back <= 5.0  # from the gust's start; measured 1.26 s
    assert controller.saturated_steps == 0
    # Unopposed, 1 N on 1 kg for 0.5 s carries it 12.5 cm; the LQR holds it to ~9.5 cm.
    assert 0.05 < _position_error(run, HOVER).max() < 0.125


def test_lqr_rejects_a_1n_gust_for_half_a_second_on_the_reference_model():
    # The same gust on the reference model: the oracle agrees with the FMU's closed loop.
    controller = LQR("paper", setpoint=HOVER)

    def gust(t):  # 1 N along X_E on [0, 0.5) s
        return (1.0, 0.0, 0.0) if t < 0.5 - 1e-9 else (0.0, 0.0, 0.0)

    # One RK4 step per communication step: within 1e-8 m of 1 ms sub-steps on this loop,
    # six orders below the 1 cm criterion, and ten times faster.
    run = closed_loop_reference(controller, stop_time=6.0, step=STEP,
                                initial={"Z": HOVER.Z}, force_E=gust, internal_step=STEP)
    back = _back_within(run, run["time"], HOVER, 0.01)
    assert back <= 5.0  # from the gust's start; measured 1.26 s
    assert controller.saturated_steps == 0
    # A 1 N push on 1 kg for 0.5 s, unopposed, would carry it 12.5 cm; the LQR holds it
    # to about 9.5 cm.
    assert 0.05 < _position_error(run, HOVER).max() < 0.125


def test_closed_loop_around_the_reference_matches_the_fmu():
    controller = LQR("paper", setpoint=HOVER)
    initial = {"Z": HOVER.Z, "Xdot": 0.5, "phi": 0.1}
    run = closed_loop_reference(controller, stop_time=2.0, step=STEP, initial=initial)
    controller.reset()
    fmu = quadfmu.simulate(controller, stop_time=2.0, step=STEP, initial=initial)
    # The same controller on both, RK4 at 1 ms on both, quaternion (FMU) against Euler
    # angles (reference): they differ by integration error, 1e-12 here; 1e-9 m and rpm
    # leave room for a machine's rounding and would still catch a one-step shift (1e-3).
    for name in ("X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "qw", "qx"):
        np.testing.assert_allclose(run[name], fmu[name], rtol=0, atol=1e-9, err_msg=name)
    for name in ("n1", "n2", "n3", "n4"):
        np.testing.assert_allclose(run[name], fmu[name], rtol=0, atol=1e-6, err_msg=name)


# ---- cascaded PID around the FMU -----------------------------------------------------------


def test_pid_flies_to_a_waypoint_1m_away():
    pid = CascadedPID("paper")
    start = HOVER
    waypoint = Setpoint(X=1.0, Z=HOVER.Z)
    pid.setpoint = waypoint
    result = quadfmu.simulate(pid, stop_time=5.0, step=STEP,
                              initial={"X": start.X, "Z": start.Z})
    _assert_sane(result, pid)
    # Stated performance: within 1 cm of the waypoint from 3 s on (measured 2.2 s) and
    # never more than 1 cm past it (measured 6.6 mm of overshoot).
    assert _back_within(result, result.time, waypoint, 0.01) <= 3.0
    assert result["X"].max() < waypoint.X + 0.01
    # Nearly straight there. Only the gyroscopic torque of eq. (14) couples the pitch into
    # roll (Ω ≠ 0 while rotors 1 and 3 differ), moving Y by 2.5e-5 m; the tilt costs some
    # height, 4e-4 m. 1 mm bounds both and catches a real cross-coupling.
    assert np.max(np.abs(result["Y"])) < 1e-3 and np.max(np.abs(result["Z"] - 1.0)) < 1e-3


def test_pid_climbs_and_turns_to_a_setpoint():
    pid = CascadedPID("paper")
    setpoint = Setpoint(X=0.5, Y=-0.5, Z=2.0, psi=math.pi / 2)
    pid.setpoint = setpoint
    result = quadfmu.simulate(pid, stop_time=6.0, step=STEP, initial={"Z": HOVER.Z})
    _assert_sane(result, pid)
    # Within 1 cm from 5 s on (measured 4.2 s: the 90° turn takes 3 s and couples in).
    assert _back_within(result, result.time, setpoint, 0.01) <= 5.0
    # The yaw loop (3 rad/s, ζ = 1) settles to 1e-3 rad well inside 6 s.
    assert abs(result["psi"][-1] - setpoint.psi) < 1e-3


def test_pid_returns_to_hover_after_a_velocity_kick():
    pid = CascadedPID("paper")
    result = _fly(pid, HOVER, {"Xdot": 0.5, "Ydot": 0.2}, stop_time=6.0)
    _assert_sane(result, pid)
    assert _back_within(result, result.time, HOVER, 0.01) <= 5.0  # measured 1.0 s


def test_reset_makes_a_second_run_repeat_the_first_bit_for_bit():
    pid = CascadedPID("paper", setpoint=Setpoint(X=1.0, Z=1.0))

    def run():
        return quadfmu.simulate(pid, stop_time=2.0, step=STEP, initial={"Z": 1.0})

    first = run()
    unreset = run()  # the integrators and the last time still hold the first run's
    pid.reset()
    second = run()
    assert np.any(unreset["X"] != first["X"])  # so reset has something to do
    for name in first.names:
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)


@pytest.mark.parametrize("controller", [LQR, CascadedPID], ids=lambda c: c.__name__)
@pytest.mark.parametrize("set_name", ["os4", "crazyflie2"])
def test_controllers_fly_the_parameter_set_they_are_given(controller, set_name):
    # os4 weighs 0.53 kg and hovers near 1946 rpm, crazyflie2 0.027 kg near 17800 rpm: the
    # gains are accelerations, so the same defaults fly both as they fly the paper set.
    ctrl = controller(set_name, setpoint=HOVER)
    result = quadfmu.simulate(ctrl, stop_time=5.0, step=STEP, parameter_set=set_name,
                              initial={"Z": HOVER.Z, "Xdot": 0.5})
    _assert_sane(result, ctrl)
    assert _back_within(result, result.time, HOVER, 0.01) <= 5.0  # measured 0.9 s
    assert ctrl.saturated_steps == 0
    hover = quadfmu.load_parameter_set(set_name).hover_rpm
    # Back at hover, the rotors are back at the set's own hover speed (to 1e-4 of it:
    # what remains of the state error, times the gains, mixed).
    assert result["n1"][-1] == pytest.approx(hover, rel=1e-4)


def test_controllers_reject_bad_setpoints_and_missing_outputs():
    with pytest.raises(OptionError, match="finite"):
        Setpoint(Z=math.inf)
    with pytest.raises(OptionError, match="Setpoint"):
        LQR("paper", setpoint=(0, 0, 1, 0))
    with pytest.raises(OptionError, match="max_rpm"):
        CascadedPID("paper", max_rpm=1000.0)  # below the hover speed
    with pytest.raises(OptionError, match="'Xdot'"):
        measured_state({"X": 0.0, "Y": 0.0, "Z": 0.0, "phi": 0.0, "theta": 0.0, "psi": 0.0})


# ---- the examples, as a user runs them -----------------------------------------------------


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_and_exits_0(path):
    done = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                          timeout=120, cwd=path.parents[1])
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip(), "an example prints what it shows"
    assert "Traceback" not in done.stderr


def test_examples_are_the_three_of_the_guide():
    assert {p.name for p in EXAMPLES} >= {
        "hover_lqr.py", "waypoints_pid.py", "linearize_hover.py"}
