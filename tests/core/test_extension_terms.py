"""Each extension term of fmu_src/core/quad_physics.h, its sign and its axis, against a closed form.

The FMU reports its state derivatives (der(state.*)) at any point, co-simulation included.
Each test reads them at a tilted, yawed, moving state with a different value on every axis
(so that a swapped axis or a flipped sign shows), once with the term and once without, and
compares the difference, which is the term alone, with the term written out here from its
definition in docs (drag, wind, external force and torque, ground effect, rotor lag) or from
the FMU's own outputs (the motors and the battery, docs/motors-and-battery.md). The paper's
part of the derivative cancels in the difference; quadfmu.reference holds it elsewhere.
tests/core/test_mutants.py breaks each term and checks that this file fails.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_driver import Slave

from quadfmu.model import parameters, reference

PAPER = parameters.load("paper").values()
RPM = math.pi / 30  # rad/s per rpm
HOVER = math.sqrt(PAPER["m"] * PAPER["g"] / (4 * PAPER["b"])) / RPM
STATES = ("X", "Y", "Z", "V1", "V2", "V3", "p", "q", "r", "qw", "qx", "qy", "qz")
# A state with every component different: tilted and yawed, moving and turning. Iyy and Izz
# differ from Ixx so that a term divided by the wrong inertia shows.
POSE = {"X": 0.3, "Y": -0.4, "Z": 2.0, "phi": 0.2, "theta": -0.3, "psi": 0.7,
        "Xdot": 1.0, "Ydot": -2.0, "Zdot": 0.5, "p": 0.5, "q": -1.0, "r": 1.5,
        "Iyy": 0.021, "Izz": 0.037, "n1": HOVER + 40, "n2": HOVER - 30, "n3": HOVER + 10,
        "n4": HOVER - 20}
# Differences of derivatives of order 1-10 computed by the same few operations: a few ulps of
# the terms (1e-15 relative); 1e-12 leaves room and a wrong sign or axis is off by the size
# of the term itself (0.1-5 here).
TOL = 1e-12


def _derivatives(fmu_path, **start):
    """der(state.*) and the named outputs of an instance initialised at start."""
    s = Slave(fmu_path).initialize(**start)
    der = dict(zip(STATES, s.getn([f"der(state.{n})" for n in STATES]), strict=True))
    s.free()
    return np.array([der[n] for n in STATES])


def _term(fmu_path, formulation, **extension):
    """The derivative with the extension less the derivative without it."""
    base = {**POSE, "formulation": formulation}
    return _derivatives(fmu_path, **base, **extension) - _derivatives(fmu_path, **base)


def _expected(formulation, force_E=(0.0, 0.0, 0.0), torque_B=(0.0, 0.0, 0.0)):
    """The derivative rows of an E-frame force per mass and a B-frame torque per inertia:
    the velocity rows get F/m in the E-frame (hybrid, eq. 27) or R^T F/m (body, eq. 24),
    the rate rows torque/inertia."""
    R = reference.rotation_matrix(POSE["phi"], POSE["theta"], POSE["psi"])
    a_E = np.asarray(force_E) / PAPER["m"]
    out = np.zeros(len(STATES))
    out[3:6] = a_E if formulation == 2 else R.T @ a_E
    out[6:9] = np.asarray(torque_B) / (PAPER["Ixx"], POSE["Iyy"], POSE["Izz"])
    return out


def _velocity_E():
    return np.array([POSE["Xdot"], POSE["Ydot"], POSE["Zdot"]])


@pytest.mark.parametrize("formulation", [1, 2])
@pytest.mark.parametrize("drag_lin, drag_quad, wind", [
    (0.3, 0.0, (0.0, 0.0, 0.0)),
    (0.0, 0.2, (0.0, 0.0, 0.0)),
    (0.3, 0.2, (2.0, 0.5, -1.5)),
])
def test_drag_opposes_the_air_velocity_along_each_axis(fmu_path, formulation, drag_lin,
                                                       drag_quad, wind):
    """F_E = −(drag_lin + drag_quad·|v − w|)·(v − w), v the E-frame velocity, w the wind."""
    term = _term(fmu_path, formulation, drag_lin=drag_lin, drag_quad=drag_quad,
                 wind_x_E=wind[0], wind_y_E=wind[1], wind_z_E=wind[2])
    air = _velocity_E() - np.asarray(wind)
    force = -(drag_lin + drag_quad * np.linalg.norm(air)) * air
    np.testing.assert_allclose(term, _expected(formulation, force_E=force), rtol=0, atol=TOL)


@pytest.mark.parametrize("formulation", [1, 2])
def test_wind_without_drag_does_nothing(fmu_path, formulation):
    term = _term(fmu_path, formulation, wind_x_E=3.0, wind_y_E=-1.0, wind_z_E=0.5)
    np.testing.assert_array_equal(term, np.zeros(len(STATES)))


@pytest.mark.parametrize("formulation", [1, 2])
def test_external_force_accelerates_along_its_own_e_frame_axis(fmu_path, formulation):
    force = (0.3, -0.7, 1.1)
    term = _term(fmu_path, formulation, Fx_E=force[0], Fy_E=force[1], Fz_E=force[2])
    np.testing.assert_allclose(term, _expected(formulation, force_E=force), rtol=0, atol=TOL)


@pytest.mark.parametrize("formulation", [1, 2])
def test_external_torque_turns_about_its_own_body_axis(fmu_path, formulation):
    torque = (0.01, -0.02, 0.03)
    term = _term(fmu_path, formulation, Mx_B=torque[0], My_B=torque[1], Mz_B=torque[2])
    np.testing.assert_allclose(term, _expected(formulation, torque_B=torque), rtol=0, atol=TOL)


@pytest.mark.parametrize("formulation", [1, 2])
def test_rotational_drag_opposes_each_rate_on_its_own_axis(fmu_path, formulation):
    """M_B = −drag_rot·(p, q, r): the roll rate brakes the roll only."""
    drag_rot = 0.004
    term = _term(fmu_path, formulation, drag_rot=drag_rot)
    rates = np.array([POSE["p"], POSE["q"], POSE["r"]])
    np.testing.assert_allclose(term, _expected(formulation, torque_B=-drag_rot * rates),
                               rtol=0, atol=TOL)


@pytest.mark.parametrize("Z, held_at", [(0.4, 0.4), (0.1, 0.15), (5.0, 5.0)])
def test_ground_effect_scales_the_thrust_along_the_body_axis(fmu_path, Z, held_at):
    """Cheeseman and Bennett: thrust times 1/(1 − (r/4Z)²), held at its value at Z = r/2
    below that height; it acts along Z_B, tilted with the vehicle (hybrid: R·e3)."""
    radius = 0.3
    start = {**POSE, "Z": Z, "formulation": 2}
    term = _derivatives(fmu_path, **start, ground_effect_radius=radius) - \
        _derivatives(fmu_path, **start)
    factor = 1.0 / (1.0 - (radius / (4.0 * held_at)) ** 2)
    w2 = (np.array([POSE[f"n{k}"] for k in range(1, 5)]) * RPM) ** 2
    U1 = PAPER["b"] * w2.sum()
    R = reference.rotation_matrix(POSE["phi"], POSE["theta"], POSE["psi"])
    expected = np.zeros(len(STATES))
    expected[3:6] = R[:, 2] * U1 / PAPER["m"] * (factor - 1.0)
    np.testing.assert_allclose(term, expected, rtol=0, atol=TOL)


@pytest.mark.parametrize("formulation", [1, 2])
def test_x_frame_rolls_and_pitches_about_the_arms_between_the_axes(fmu_path, formulation):
    """Rotors at 45°, 1 front-left, 2 front-right, 3 back-right, 4 back-left, each arm l/√2
    along both body axes: U2 = b·l/√2·(ω1² + ω4² − ω2² − ω3²), U3 = b·l/√2·(ω3² + ω4² −
    ω1² − ω2²) in place of eqs. (18), (19); the thrust and U4 are unchanged."""
    term = _term(fmu_path, formulation, configuration=2)
    w2 = (np.array([POSE[f"n{k}"] for k in range(1, 5)]) * RPM) ** 2
    b, arm = PAPER["b"], PAPER["l"]
    x_frame = b * arm / math.sqrt(2) * np.array([w2[0] + w2[3] - w2[1] - w2[2],
                                                 w2[2] + w2[3] - w2[0] - w2[1]])
    plus = b * arm * np.array([w2[3] - w2[1], w2[2] - w2[0]])
    torque = (*(x_frame - plus), 0.0)
    # Differences of squared speeds of 1.5e5 rad2/s2 that cancel to 1e3: rounding of 1e-11
    # relative to the torques.
    np.testing.assert_allclose(term, _expected(formulation, torque_B=torque), rtol=0, atol=1e-9)


def test_rotor_lag_moves_each_rotor_towards_its_own_command(fmu_path):
    """tau·n' = n_cmd − n for each rotor; the thrust and torques follow n, not n_cmd."""
    tau = 0.05
    s = Slave(fmu_path).initialize(**POSE, tau_rotor=tau)
    actual = np.array(s.getn([f"n{k}_actual" for k in range(1, 5)]))
    command = actual + (200.0, -150.0, 75.0, -25.0)
    s.rpm(*command)
    der_n = np.array(s.getn([f"der(state.n{k})" for k in range(1, 5)]))
    U = np.array(s.getn(["U1", "U2", "U3", "U4"]))
    s.free()
    # (n_cmd − n)/tau of a few thousand rpm: rounding of 1e-12 rpm/s.
    np.testing.assert_allclose(der_n, (command - actual) / tau, rtol=1e-14, atol=1e-9)
    w2 = (actual * RPM) ** 2
    b, arm, d = PAPER["b"], PAPER["l"], PAPER["d"]
    expected = (b * w2.sum(), b * arm * (w2[3] - w2[1]), b * arm * (w2[2] - w2[0]),
                d * (-w2[0] + w2[1] - w2[2] + w2[3]))
    np.testing.assert_allclose(U, expected, rtol=1e-12, atol=1e-15)  # the same sums


def test_rotor_limits_clip_each_rotor_and_the_thrust_follows(fmu_path):
    s = Slave(fmu_path).initialize(n_max=3900.0, n_min=3600.0, **POSE)
    s.rpm(4000.0, 3500.0, 3700.0, 3950.0)
    actual = s.getn([f"n{k}_actual" for k in range(1, 5)])
    U1, U4 = s.get("U1", "U4")
    s.free()
    assert actual == [3900.0, 3600.0, 3700.0, 3900.0]
    w2 = (np.array(actual) * RPM) ** 2
    assert math.isclose(U1, PAPER["b"] * w2.sum(), rel_tol=1e-14)  # a few ulps of a sum
    assert math.isclose(U4, PAPER["d"] * (-w2[0] + w2[1] - w2[2] + w2[3]), rel_tol=1e-12)


# ---- motors and battery (input_mode 2) --------------------------------------------------

MOTOR = {"input_mode": 2, **{k: v for k, v in POSE.items() if not k.startswith("n")},
         "p": 0.0, "q": 0.0}
THROTTLE_START = (0.5, 0.5, 0.5, 0.5)
THROTTLE = (0.7, 0.45, 0.6, 0.4)  # rotors 1 and 3 (counter-clockwise) speed up, 2 and 4 slow


def _motor_instance(fmu_path):
    """Settled at 50 % throttle, then the throttles of THROTTLE: the rotors accelerate."""
    s = Slave(fmu_path).initialize(**MOTOR, **{f"throttle{k}": t for k, t in
                                                enumerate(THROTTLE_START, start=1)})
    s.set(**{f"throttle{k}": t for k, t in enumerate(THROTTLE, start=1)})
    return s


def test_motors_reaction_torque_turns_the_body_against_the_rotors_speeding_up(fmu_path):
    """Izz·r' = U4 − Jtp·Σ s_k·ω_k' with the spins s = (+1, −1, +1, −1) (docs/conventions.md)
    at p = q = 0: rotors 1 and 3 (counter-clockwise from above) speeding up turn the body
    clockwise, and U4 is the rotors' drag torque of the speeds they have."""
    s = _motor_instance(fmu_path)
    der_r = s.get("der(state.r)")
    omega_dot = np.array(s.getn([f"der(state.n{k})" for k in range(1, 5)])) * RPM
    U4 = s.get("U4")
    s.free()
    spins = np.array([1.0, -1.0, 1.0, -1.0])
    reaction = -PAPER["Jtp"] * (spins @ omega_dot)
    assert abs(reaction) > 0.1 * abs(U4)  # the term is there to be seen
    # r' of order 1-100 rad/s2 from the same products: rounding of 1e-13.
    assert math.isclose(der_r, (U4 + reaction) / POSE["Izz"], rel_tol=1e-12, abs_tol=1e-12)


def test_each_motor_is_driven_by_its_own_throttle_from_the_pack(fmu_path):
    """The battery and motor equations of docs/motors-and-battery.md from the outputs:
    V_batt = cells·OCV(SoC) − R_batt·I_batt (OCV(1) = 4.1029 V), i_k = (t_k·V_batt − ω_k/K_v)/R_m,
    I_batt = Σ t_k·i_k + i_avionics, J_tp·ω_k' = (i_k − i_0)/K_v − d·ω_k², and
    SoC' = −I_batt/(3.6·capacity) (mAh to A.s)."""
    s = _motor_instance(fmu_path)
    names = ["V_batt", "I_batt", "SoC", "der(state.SoC)"]
    V, I_batt, SoC, der_SoC = s.getn(names)
    i = np.array(s.getn([f"i{k}" for k in range(1, 5)]))
    omega = np.array(s.getn([f"n{k}_actual" for k in range(1, 5)])) * RPM
    omega_dot = np.array(s.getn([f"der(state.n{k})" for k in range(1, 5)])) * RPM
    p = {n: s.get(n) for n in ("Kv", "R_m", "i_0", "capacity", "R_batt", "i_avionics")}
    s.free()
    kv = p["Kv"] * RPM  # rad/s per volt
    t = np.array(THROTTLE)
    assert SoC == 1.0
    # Rounding of the few operations on volts and amperes: 1e-12 relative.
    assert math.isclose(V, 3 * 4.1029 - p["R_batt"] * I_batt, rel_tol=1e-12)
    np.testing.assert_allclose(i, (t * V - omega / kv) / p["R_m"], rtol=1e-12, atol=1e-12)
    assert math.isclose(I_batt, t @ i + p["i_avionics"], rel_tol=1e-12)
    np.testing.assert_allclose(
        omega_dot, ((i - p["i_0"]) / kv - PAPER["d"] * omega**2) / PAPER["Jtp"],
        rtol=1e-10, atol=1e-6)  # a difference of two torques of 1e-2 N.m over Jtp = 4e-5
    assert math.isclose(der_SoC, -I_batt / (3.6 * p["capacity"]), rel_tol=1e-14)
    assert np.all(np.diff(np.sign(omega_dot)) != 0)  # each rotor goes its own way
