"""The numpy reference model against the paper's equations and against itself.

The reference model is the oracle for the C core, so these tests hold it to
hand-computed values, to identities between the equations, to exact
solutions and to scipy at tight tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadfmu.model import paper
from quadfmu.model import reference as ref
from quadfmu.model.parameters import PARAMETER_SET_DIR

PAPER_SET = ref.Parameters.from_toml(PARAMETER_SET_DIR / "paper.toml")

# Rounding of double-precision products and sums of order-one numbers: a few
# units in the last place of 1.
ROUNDING = 1e-14


def random_angles(rng, n):
    """n attitudes (phi, theta, psi) in rad, theta kept 0.1 rad away from ±90°."""
    return (
        rng.uniform(-math.pi, math.pi, n),
        rng.uniform(-math.pi / 2 + 0.1, math.pi / 2 - 0.1, n),
        rng.uniform(-math.pi, math.pi, n),
    )


def random_rpm_profile(seed, n_intervals, spread):
    """Rotor speeds around hover, new random values on every communication interval."""
    rng = np.random.default_rng(seed)
    return paper.HOVER_RPM + rng.uniform(-spread, spread, (n_intervals, 4))


def hamilton(a, b):
    """Quaternion product a ⊗ b, scalar first."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def axis_quaternion(axis, angle):
    q = np.zeros(4)
    q[0] = math.cos(angle / 2)
    q[1 + axis] = math.sin(angle / 2)
    return q


# --------------------------------------------------------------------------
# Inputs and controls
# --------------------------------------------------------------------------


def test_omega_from_rpm_is_n_times_pi_over_30():
    assert ref.omega_from_rpm(30.0) == pytest.approx(math.pi, rel=ROUNDING)
    assert ref.omega_from_rpm(3760.0) == pytest.approx(3760 * math.pi / 30, rel=ROUNDING)


@pytest.mark.parametrize("case", sorted(paper.CASES))
def test_controls_reproduce_hand_computed_values_for_table1_cases(case):
    n1, n2, n3, n4 = paper.CASES[case]
    P = PAPER_SET
    c = (math.pi / 30) ** 2  # ω² = c·n²
    expected = (
        P.b * c * (n1**2 + n2**2 + n3**2 + n4**2),
        P.b * P.l * c * (n4**2 - n2**2),
        P.b * P.l * c * (n3**2 - n1**2),
        P.d * c * (-(n1**2) + n2**2 - n3**2 + n4**2),
    )
    got = ref.controls(ref.omega_from_rpm(paper.CASES[case]), P)
    for name, value, hand in zip(("U1", "U2", "U3", "U4"), got, expected, strict=True):
        if hand == 0:
            # Equal rpm give bitwise equal ω², so a torque from a balanced pair is exactly 0.
            assert value == 0.0, name
        else:
            # ω² ≈ 1.6e5 carries a rounding of ~2e-11; the differences of
            # ω² (down to 2·c ≈ 0.02) keep a relative error below ~1e-9.
            assert value == pytest.approx(hand, rel=1e-9), name


def test_case_2_has_roll_torque_only_up_to_a_tiny_yaw_torque():
    # 3761² − 3759² = 2·2·3760 and −3760² + 3759² − 3760² + 3761² = 2: the
    # paper's "U3 = U4 = 0" holds for U3 exactly and for U4 only to 2·d·(π/30)².
    P = PAPER_SET
    U1, U2, U3, U4 = ref.controls(ref.omega_from_rpm(paper.CASES[2]), P)
    c = (math.pi / 30) ** 2
    assert U2 == pytest.approx(
        P.b * P.l * c * (3761**2 - 3759**2), rel=1e-12
    )  # rounding, see above
    assert U3 == 0.0
    assert U4 == pytest.approx(2 * P.d * c, rel=1e-6)  # a difference of size 2 out of 5.7e7
    assert abs(U4) < 1e-4 * abs(U2)


def test_controls_equal_the_movement_vector_of_eq_22():
    omega = ref.omega_from_rpm(random_rpm_profile(seed=1, n_intervals=20, spread=300))
    u_B = ref.movement_vector(omega, PAPER_SET)
    U = np.stack(ref.controls(omega, PAPER_SET), axis=-1)
    assert np.all(u_B[:, :2] == 0.0)
    # Same sums of ω² ≈ 1.6e5 in another order: agreement to the rounding of those sums.
    assert np.all(np.abs(u_B[:, 2:] - U) <= 1e-12 * np.abs(U).max(axis=0))


def test_gyro_residual_sums_rotor_speeds_with_alternating_signs():
    omega = np.array([1.0, 20.0, 300.0, 4000.0])
    assert ref.gyro_residual(omega) == -1.0 + 20.0 - 300.0 + 4000.0
    # Case 4 spins the clockwise pair 2 rpm faster and the other pair 2 rpm slower.
    assert ref.gyro_residual(ref.omega_from_rpm(paper.CASES[4])) == pytest.approx(
        4 * math.pi / 30,
        rel=1e-9,  # difference of speeds ≈ 394 rad/s rounded to 1e-13
    )


def test_gyroscopic_torque_is_plus_jtp_omega_b_cross_ez_times_omega_for_eq_20_spins():
    p, q, r, Jtp = 0.3, -0.7, 1.1, 4e-5
    omega = np.array([400.0, 390.0, 395.0, 420.0])
    Omega = ref.gyro_residual(omega)
    h = ref.rotor_angular_momentum(omega, Jtp, gyro_form=1)
    assert h == pytest.approx(-Jtp * Omega, rel=ROUNDING)
    torque = ref.gyroscopic_torque(np.array([p, q, r]), h)
    expected = Jtp * np.cross([p, q, r], [0.0, 0.0, 1.0]) * Omega
    np.testing.assert_allclose(torque, expected, rtol=ROUNDING, atol=0)
    # Eq. (14) as printed: the opposite sign.
    printed = ref.gyroscopic_torque(np.array([p, q, r]),
                                    ref.rotor_angular_momentum(omega, Jtp, gyro_form=2))
    np.testing.assert_allclose(printed, [-Jtp * q * Omega, Jtp * p * Omega, 0.0], rtol=ROUNDING)


# --------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------


def test_rotation_matrix_of_eq_7_is_orthonormal_with_determinant_one():
    R = ref.rotation_matrix(*random_angles(np.random.default_rng(2), 500))
    identity = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), identity, atol=ROUNDING)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=ROUNDING)


def test_rotation_matrix_is_yaw_times_pitch_times_roll():
    phi, theta, psi = 0.4, -0.9, 2.5

    def about(axis, angle):
        c, s = math.cos(angle), math.sin(angle)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        M = np.eye(3)
        M[i, i], M[i, j], M[j, i], M[j, j] = c, -s, s, c
        return M

    expected = about(2, psi) @ about(1, theta) @ about(0, phi)
    np.testing.assert_allclose(ref.rotation_matrix(phi, theta, psi), expected, atol=ROUNDING)


def test_euler_rates_of_eq_8_reproduce_the_rotation_derivative_r_times_s_omega():
    # η̇ = T·ω^B must move R(η) exactly as Ṙ = R·S(ω^B). dR/dt along η̇ by
    # central differences with ε = 1e-6: truncation ~ε² ≈ 1e-12, rounding
    # ~1e-16/ε ≈ 1e-10, so 1e-8 leaves a wide margin and still catches any
    # wrong sign or swapped entry (errors of order 1).
    rng = np.random.default_rng(3)
    eps = 1e-6
    for phi, theta, psi in zip(*random_angles(rng, 50), strict=True):
        omega_B = rng.uniform(-2, 2, 3)
        eta = np.array([phi, theta, psi])
        eta_dot = ref.euler_rate_matrix(phi, theta) @ omega_B
        dR = (
            ref.rotation_matrix(*(eta + eps * eta_dot))
            - ref.rotation_matrix(*(eta - eps * eta_dot))
        ) / (2 * eps)
        np.testing.assert_allclose(dR, ref.rotation_matrix(*eta) @ ref.skew(omega_B), atol=1e-8)


def test_gravity_of_eq_13_is_earth_gravity_seen_from_the_body():
    P = PAPER_SET
    for phi, theta, psi in zip(*random_angles(np.random.default_rng(4), 50), strict=True):
        R = ref.rotation_matrix(phi, theta, psi)
        np.testing.assert_allclose(
            ref.gravity_body(phi, theta, P),
            R.T @ ref.gravity_earth(P),
            atol=ROUNDING * P.m * P.g,
        )


# --------------------------------------------------------------------------
# Attitude conversions
# --------------------------------------------------------------------------


def test_euler_from_rotation_inverts_eq_7_away_from_gimbal_lock():
    angles = random_angles(np.random.default_rng(5), 500)
    recovered = ref.euler_from_rotation(ref.rotation_matrix(*angles))
    for a, b in zip(angles, recovered, strict=True):
        # atan2 of entries of an orthonormal R: error a few ulp of π, and
        # cos θ >= sin 0.1 keeps the problem well conditioned.
        np.testing.assert_allclose(b, a, atol=1e-13)


@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2])
def test_euler_from_rotation_reports_phi_zero_at_gimbal_lock(theta):
    phi, psi = 0.3, 1.0
    R = ref.rotation_matrix(phi, theta, psi)
    phi_out, theta_out, psi_out = ref.euler_from_rotation(R)
    assert phi_out == 0.0
    assert theta_out == pytest.approx(theta, abs=1e-15)  # atan2(±1, ~1e-17)
    # Only ψ − φ (θ = +90°) or ψ + φ (θ = −90°) is defined; φ = 0 puts it all in ψ.
    expected_psi = psi - phi if theta > 0 else psi + phi
    assert psi_out == pytest.approx(expected_psi, abs=1e-14)  # atan2 of exact-ish sin, cos
    np.testing.assert_allclose(ref.rotation_matrix(phi_out, theta_out, psi_out), R, atol=1e-14)


def test_wrap_angle_maps_into_minus_pi_exclusive_to_pi_inclusive():
    assert ref.wrap_angle(math.pi) == math.pi
    assert ref.wrap_angle(-math.pi) == math.pi
    assert ref.wrap_angle(0.25) == 0.25  # values inside are returned untouched
    assert ref.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=ROUNDING)
    assert ref.wrap_angle(-5 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=ROUNDING)


def test_quaternion_is_scalar_first_with_nonnegative_qw_and_matches_z_y_x_product():
    rng = np.random.default_rng(6)
    phi, theta, psi = random_angles(rng, 200)
    # Add rotations near 180° (trace near −1), where the naive formula fails.
    phi = np.concatenate([phi, [math.pi, math.pi - 1e-9, 0.0, 0.0]])
    theta = np.concatenate([theta, [0.0, 0.0, 0.0, 1e-9]])
    psi = np.concatenate([psi, [0.0, 0.0, math.pi, -math.pi + 1e-9]])
    q = ref.quaternion_from_rotation(ref.rotation_matrix(phi, theta, psi))
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=ROUNDING)
    for k in range(len(phi)):
        expected = hamilton(
            axis_quaternion(2, psi[k]),
            hamilton(axis_quaternion(1, theta[k]), axis_quaternion(0, phi[k])),
        )
        expected *= 1.0 if expected[0] > 0 else -1.0
        # Shepperd's method: error a few ulp whatever the rotation.
        np.testing.assert_allclose(q[k], expected, atol=1e-13)
    np.testing.assert_allclose(
        ref.rotation_from_quaternion(q), ref.rotation_matrix(phi, theta, psi), atol=1e-13
    )


# --------------------------------------------------------------------------
# Simulation
# --------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ref.FORMULATIONS)
def test_hover_rpm_holds_pose_for_10_s(formulation):
    initial = {"X": 1.0, "Y": -2.0, "Z": 3.0, "psi": 0.7}
    out = ref.simulate(
        paper.CASES[1],
        PAPER_SET,
        stop_time=10.0,
        step=0.01,
        formulation=formulation,
        initial=initial,
    )
    # b is m·g/(4·ω²) to the last bit, so the net force is zero to rounding
    # (~1e-15 m/s²); over 10 s that moves the vehicle by < 1e-13 m. 1e-9 would
    # still catch a force error of 2e-11 m/s² (0.5·a·t² at t = 10 s).
    for name in ("X", "Y", "Z", "phi", "theta", "psi"):
        expected = initial.get(name, 0.0)
        np.testing.assert_allclose(out[name], expected, rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(out["U1"], PAPER_SET.m * PAPER_SET.g, rtol=ROUNDING)


@pytest.mark.parametrize("formulation", ref.FORMULATIONS)
def test_zero_thrust_is_free_fall_with_the_initial_earth_velocity(formulation):
    # ω^B = 0 keeps the attitude fixed; the trajectory is a parabola, which RK4
    # integrates exactly, so only rounding (~1e-14 m) separates it from
    # X = Xdot0·t, Z = Zdot0·t − g·t²/2.
    initial = {"phi": 0.3, "theta": -0.2, "psi": 1.0, "Xdot": 2.0, "Ydot": -1.0, "Zdot": 5.0}
    out = ref.simulate(
        [0.0] * 4, PAPER_SET, stop_time=2.0, step=0.1, formulation=formulation, initial=initial
    )
    t = out["time"]
    g = PAPER_SET.g
    np.testing.assert_allclose(out["X"], 2.0 * t, atol=1e-12)
    np.testing.assert_allclose(out["Y"], -1.0 * t, atol=1e-12)
    np.testing.assert_allclose(out["Z"], 5.0 * t - 0.5 * g * t**2, atol=1e-12)
    np.testing.assert_allclose(out["Zdot"], 5.0 - g * t, atol=1e-12)
    np.testing.assert_allclose(out["phi"], 0.3, atol=1e-14)  # attitude untouched but for rounding


def test_time_is_k_times_step_and_inputs_are_held_per_interval():
    rpm = random_rpm_profile(seed=7, n_intervals=30, spread=10)
    out = ref.simulate(rpm, PAPER_SET, stop_time=3.0, step=0.1, internal_step=0.05)
    assert np.array_equal(out["time"], np.arange(31) * 0.1)  # exact: computed, not accumulated
    U = np.stack(ref.controls(ref.omega_from_rpm(rpm), PAPER_SET), axis=-1)
    got = np.stack([out[name] for name in ("U1", "U2", "U3", "U4")], axis=-1)
    assert np.array_equal(got[:-1], U)  # row k shows the rpm of interval k
    assert np.array_equal(got[-1], U[-1])  # the last row repeats the last interval
    assert set(out) == set(ref.OUTPUT_NAMES)


def test_number_of_substeps_is_not_thrown_off_by_rounding_of_the_ratio():
    assert ref.number_of_substeps(0.001, 0.001) == 1
    assert ref.number_of_substeps(0.01, 0.001) == 10
    assert ref.number_of_substeps(0.3, 0.1) == 3  # 0.3/0.1 = 2.9999999999999996
    assert ref.number_of_substeps(0.7, 0.1) == 7  # 0.7/0.1 = 6.999999999999999
    assert ref.number_of_substeps(0.01, 0.003) == 4
    assert ref.number_of_substeps(0.001, 0.01) == 1


def _runs_by_formulation(rpm, initial, formulations):
    """Each formulation's run of rpm from `initial`, by DOP853 at rtol = atol = 1e-12 over
    2 s in 40 intervals."""
    return {formulation: ref.simulate(rpm, PAPER_SET, stop_time=2.0, step=0.05,
                                      formulation=formulation, method="solve_ivp",
                                      initial=initial)
            for formulation in formulations}


def _assert_same_motion(runs, other):
    # Global errors of the runs are ~1e-10, so 1e-8 (in m, rad, m/s, rad/s) checks that
    # both formulations describe the same motion.
    for name in ref.OUTPUT_NAMES:
        np.testing.assert_allclose(runs[other][name], runs["body"][name], rtol=0, atol=1e-8,
                                   err_msg=name)


def test_body_and_hybrid_formulations_agree_on_random_rpm_profiles():
    for seed in (10, 11, 12):
        rpm = random_rpm_profile(seed, n_intervals=40, spread=40)
        runs = _runs_by_formulation(rpm, {"u": 1.0, "w": -0.5, "p": 0.2, "r": -0.4},
                                    ("body", "hybrid"))
        assert np.abs(runs["body"]["phi"]).max() > 0.05  # the profile does move the attitude
        _assert_same_motion(runs, "hybrid")


def test_rotation_variant_agrees_with_euler_variants_away_from_the_singularity():
    rpm = random_rpm_profile(13, n_intervals=40, spread=40)
    initial = {"phi": 0.2, "theta": -0.3, "psi": 2.9, "Xdot": 1.0, "q": 0.3, "r": 0.5}
    runs = _runs_by_formulation(rpm, initial, ("body", "rotation"))
    assert np.abs(runs["body"]["theta"]).max() < 1.2  # stays away from ±90°
    _assert_same_motion(runs, "rotation")


def test_rk4_converges_to_solve_ivp_with_order_four():
    # A fast, nutating spin makes the motion far from polynomial in t, so RK4
    # has a visible truncation error (1e-6 .. 1e-3 here), well above the
    # ~1e-10 of DOP853 at 1e-12; halving the step must cut it by about 2⁴.
    rpm = random_rpm_profile(14, n_intervals=10, spread=30)
    initial = {"u": 2.0, "v": -1.0, "p": 0.6, "q": -0.4, "r": 5.0}
    kwargs = dict(stop_time=2.0, step=0.2, formulation="body", initial=initial)
    exact = ref.simulate(rpm, PAPER_SET, method="solve_ivp", **kwargs)
    names = ("X", "Y", "Z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")

    def error(h):
        out = ref.simulate(rpm, PAPER_SET, method="rk4", internal_step=h, **kwargs)
        return max(np.abs(out[name] - exact[name]).max() for name in names)

    errors = [error(h) for h in (0.04, 0.02, 0.01)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert errors[-1] > 1e-8  # still far above the reference's own error
    # The observed order approaches 4 from either side as h shrinks; ±0.4
    # allows for the leading error term not yet fully dominating.
    assert all(3.6 < order < 4.4 for order in orders), (errors, orders)


@pytest.mark.parametrize("formulation", ref.FORMULATIONS)
def test_torque_free_tumble_conserves_energy_and_earth_frame_angular_momentum(formulation):
    # Rotors 1, 3 at 3000 rpm and 2, 4 at 4000 rpm give U2 = U3 = 0 and a
    # large Ω; with d negligible U4 vanishes too, leaving only the Euler term
    # of eq. (10) and the gyroscopic term of eq. (14). That is the torque
    # −ω^B × h·e_z of the rotors' angular momentum h (−Jtp·Ω for the spins of
    # eq. 20, the default gyro_form 1), so R·(I·ω^B + h·e_z) and ½·ω^B·I·ω^B
    # (the gyroscopic torque does no work) must stay constant.
    P = ref.Parameters.from_dict({**PAPER_SET.as_dict(), "d": 1e-300, "Jtp": 2e-4})
    rpm = [3000.0, 4000.0, 3000.0, 4000.0]
    h = ref.rotor_angular_momentum(ref.omega_from_rpm(rpm), P.Jtp, P.gyro_form)
    out = ref.simulate(
        rpm,
        P,
        stop_time=3.0,
        step=0.05,
        formulation=formulation,
        initial={"p": 1.0, "q": 0.5, "r": 3.0},
    )
    inertia = np.array([P.Ixx, P.Iyy, P.Izz])
    omega_B = np.stack([out["p"], out["q"], out["r"]], axis=-1)
    R = ref.rotation_matrix(out["phi"], out["theta"], out["psi"])
    H = np.einsum("kij,kj->ki", R, inertia * omega_B + np.array([0.0, 0.0, h]))
    energy = 0.5 * np.sum(inertia * omega_B**2, axis=-1)
    assert np.ptp(out["p"]) > 0.5  # the rates do change: the test is not trivial
    # RK4 at 1 ms with rates and precession of a few rad/s: relative drift ~1e-12.
    np.testing.assert_allclose(
        H, np.broadcast_to(H[0], H.shape), rtol=0, atol=1e-8 * np.linalg.norm(H[0])
    )
    np.testing.assert_allclose(energy, energy[0], rtol=1e-8)


def test_rotation_variant_flies_a_loop_through_theta_90_degrees():
    # Hover thrust and a pure pitch rate: no torque acts (Ω = 0, ω^B × I·ω^B = 0),
    # so R(t) = Ry(q0·t) exactly and the translation has a closed form. RK4 at
    # 1 ms with q0·h = 2e-3 is accurate to ~(q0·h)⁴ ≈ 1e-11; 1e-8 leaves margin.
    q0, stop = 2.0, 2.0
    out = ref.simulate(
        paper.CASES[1],
        PAPER_SET,
        stop_time=stop,
        step=0.01,
        formulation="rotation",
        initial={"q": q0},
    )
    t, g = out["time"], PAPER_SET.g
    angle = q0 * t  # runs to 4 rad, through 90° and 180°
    for name in ref.OUTPUT_NAMES:
        assert np.all(np.isfinite(out[name])), name
    np.testing.assert_allclose(out["X"], g / q0 * t - g / q0**2 * np.sin(angle), atol=1e-8)
    np.testing.assert_allclose(
        out["Z"], g / q0**2 * (1 - np.cos(angle)) - 0.5 * g * t**2, atol=1e-8
    )
    np.testing.assert_allclose(out["Y"], 0.0, atol=1e-12)  # nothing pushes sideways
    sign = np.where(np.cos(angle / 2) >= 0, 1.0, -1.0)  # qw >= 0
    np.testing.assert_allclose(out["qw"], sign * np.cos(angle / 2), atol=1e-8)
    np.testing.assert_allclose(out["qy"], sign * np.sin(angle / 2), atol=1e-8)
    # Euler outputs: θ folds back at 90°; past it the same attitude is (180°, 180° − θ, 180°).
    assert np.all(np.abs(out["theta"]) <= math.pi / 2)
    past = (angle > math.pi / 2 + 0.1) & (angle < 3 * math.pi / 2 - 0.1)
    np.testing.assert_allclose(out["theta"][past], math.pi - angle[past], atol=1e-8)
    np.testing.assert_allclose(np.abs(out["phi"][past]), math.pi, atol=1e-8)
    np.testing.assert_allclose(np.abs(out["psi"][past]), math.pi, atol=1e-8)


# --------------------------------------------------------------------------
# Input checking
# --------------------------------------------------------------------------


def test_parameters_from_dict_rejects_missing_unknown_and_nonpositive_values():
    values = PAPER_SET.as_dict()
    assert ref.Parameters.from_dict(values) == PAPER_SET
    with pytest.raises(ValueError, match="missing"):
        ref.Parameters.from_dict({k: v for k, v in values.items() if k != "Izz"})
    with pytest.raises(ValueError, match="unknown"):
        ref.Parameters.from_dict({**values, "rho": 1.2})
    with pytest.raises(ValueError, match="positive"):
        ref.Parameters.from_dict({**values, "m": 0.0})
    with pytest.raises(TypeError):
        ref.Parameters.from_dict({**values, "l": "0.25"})


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(stop_time=1.005), "whole number of steps"),
        (dict(schedule=np.full((7, 4), 3760.0)), "rows"),
        (dict(schedule=[3760.0] * 3), "shape"),
        (dict(initial={"Xdot": 1.0, "u": 1.0}), "either"),
        (dict(initial={"x": 1.0}), "unknown initial"),
        (dict(formulation="quaternion"), "formulation"),
        (dict(method="euler"), "method"),
        (dict(step=0.0), "step"),
    ],
)
def test_simulate_rejects_bad_input(change, message):
    arguments = dict(schedule=paper.CASES[1], stop_time=0.1, step=0.01)
    arguments.update(change)
    schedule = arguments.pop("schedule")
    with pytest.raises(ValueError, match=message):
        ref.simulate(schedule, PAPER_SET, **arguments)
