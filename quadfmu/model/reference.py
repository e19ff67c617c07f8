"""Numpy reference model of the quadcopter of Benić, Piljek and Kotarski (2016).

This module is the independent oracle for the C model core: it follows the
paper equation by equation and never calls the compiled code. Frames, angles
and quaternion order follow docs/conventions.md.

Symbols (paper -> name here -> unit, SI throughout, angles in radians):

    ξ = (X, Y, Z)         X, Y, Z              m      CoG position in the E-frame (eq. 1)
    η = (φ, θ, ψ)         phi, theta, psi      rad    roll, pitch, yaw (eq. 2)
    v^B = (u, v, w)       u, v, w, v_B         m/s    linear velocity in the B-frame (eq. 5)
    ω^B = (p, q, r)       p, q, r, omega_B     rad/s  angular velocity in the B-frame (eq. 5)
    ξ̇                     Xdot, Ydot, Zdot     m/s    linear velocity in the E-frame (eq. 25)
    n_i                   n                    rpm    rotor speed inputs
    ω_i                   omega                rad/s  rotor speeds, ω = n·π/30
    Ω                     Omega                rad/s  gyroscopic residual speed (eq. 14)
    U1                    U1                   N      total thrust (eq. 16)
    U2, U3, U4            U2, U3, U4           N.m    roll, pitch, yaw torques (eqs. 18-20)
    R, T                  R, T                 -      rotation and Euler-rate matrices (eqs. 7, 8)
    m, g, l               m, g, l              kg, m/s2, m
    I_xx, I_yy, I_zz      Ixx, Iyy, Izz        kg.m2  principal moments of inertia (eq. 9)
    b, d                  b, d                 N.s2, N.m.s2  thrust and drag factors (eqs. 17, 21)
    J_TP                  Jtp                  kg.m2  rotor (propeller + motor) inertia (eq. 14)
    s_k                   ROTOR_SPIN           -      +1: rotor k spins counter-clockwise seen
                                                      from above (about +Z_B), -1: clockwise
    h                     h                    kg.m2/s  rotors' angular momentum along Z_B

Three formulations share one state layout, owned by `pack_state` and
`unpack_state`: position ξ, then the attitude, then a linear velocity, then ω^B.

    "body"      eq. (24): attitude η, velocity v^B.
    "hybrid"    eq. (27): attitude η, velocity ξ̇.
    "rotation"  attitude carried as R itself (Ṙ = R·S(ω^B)), velocity v^B. It has
                no singularity at θ = ±90° and is the oracle for loops.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from quadfmu.checks import positive_number
from quadfmu.model import vehicle
from quadfmu.model.rotations import (  # noqa: F401 - the kinematics, importable here as before
    GIMBAL_LOCK_COS,
    _cross,
    euler_from_rotation,
    euler_rate_matrix,
    quaternion_from_rotation,
    rotation_from_quaternion,
    rotation_matrix,
    skew,
    wrap_angle,
)
from quadfmu.model.vehicle import GYRO_FORMS, PARAMETER_UNITS, Parameters, _as_parameters  # noqa: F401

# The FMU's two formulations and a third of the reference's own (the module docstring).
FORMULATIONS = (*vehicle.FORMULATIONS, "rotation")

# The rotor spins that eq. (20) implies: rotor k's yaw torque on the body is the reaction
# −s_k·d·ω_k² to the air's drag on its propeller, and eq. (20) gives −d·ω² for rotors 1, 3.
ROTOR_SPIN = (1.0, -1.0, 1.0, -1.0)

METHODS = ("rk4", "solve_ivp")

OUTPUT_NAMES = tuple(
    "time X Y Z phi theta psi u v w Xdot Ydot Zdot p q r U1 U2 U3 U4 qw qx qy qz".split()
)


# Relative slack when turning step / internal_step into a number of RK4
# sub-steps, so that a ratio that is an integer up to rounding (0.001 / 0.001,
# 0.01 / 0.001) is not rounded up to one sub-step too many.
_SUBSTEP_SLACK = 1e-9

# Largest mismatch, in communication steps, accepted between stop_time and a
# whole number of steps (5.0 / 0.01 is 500.00000000000006 in floating point).
_STOP_TIME_SLACK = 1e-9


# ---- Inputs: rotor speeds, controls and the movement vector ------------------------------


def omega_from_rpm(n):
    """Rotor angular speed ω = n·π/30 in rad/s from n in rpm (text before Table 1)."""
    return np.asarray(n, dtype=float) * np.pi / 30.0


def controls(omega, params):
    """Controllable variables (U1, U2, U3, U4) from rotor speeds, eqs. (16), (18)-(20).

    `omega` has shape (..., 4) in rad/s. U1 = b·Σω_i² (N), U2 = b·l·(ω4² − ω2²),
    U3 = b·l·(ω3² − ω1²), U4 = d·(−ω1² + ω2² − ω3² + ω4²) (N.m).
    """
    P = _as_parameters(params)
    w = np.asarray(omega, dtype=float)
    w1, w2, w3, w4 = w[..., 0] ** 2, w[..., 1] ** 2, w[..., 2] ** 2, w[..., 3] ** 2
    U1 = P.b * (w1 + w2 + w3 + w4)
    U2 = P.b * P.l * (w4 - w2)
    U3 = P.b * P.l * (w3 - w1)
    U4 = P.d * (-w1 + w2 - w3 + w4)
    return U1, U2, U3, U4


def movement_matrix(params) -> np.ndarray:
    """Movement matrix E_B of eq. (22), shape (6, 4): u_B = E_B·ω²."""
    P = _as_parameters(params)
    b, bl, d = P.b, P.b * P.l, P.d
    return np.array(
        [
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [b, b, b, b],
            [0.0, -bl, 0.0, bl],
            [-bl, 0.0, bl, 0.0],
            [-d, d, -d, d],
        ]
    )


def movement_vector(omega, params) -> np.ndarray:
    """Movement vector u_B = [0, 0, U1, U2, U3, U4] = E_B·ω², eqs. (15), (22)."""
    w = np.asarray(omega, dtype=float)
    return (w**2) @ movement_matrix(params).T


def gyro_residual(omega):
    """Residual rotor speed Ω = −ω1 + ω2 − ω3 + ω4 in rad/s, eq. (14)."""
    w = np.asarray(omega, dtype=float)
    return -w[..., 0] + w[..., 1] - w[..., 2] + w[..., 3]


class Inputs(NamedTuple):
    """What the dynamics needs from the rotor speeds, constant over an interval."""

    U1: float
    U2: float
    U3: float
    U4: float
    Omega: float
    h: float  # rotors' angular momentum along Z_B, see rotor_angular_momentum


def inputs_from_rpm(n, params) -> Inputs:
    """Controls (eqs. 16, 18-20), Ω (eq. 14) and the rotors' angular momentum h for the
    four rotor speeds n in rpm."""
    P = _as_parameters(params)
    omega = omega_from_rpm(n)
    U1, U2, U3, U4 = controls(omega, P)
    h = rotor_angular_momentum(omega, P.Jtp, P.gyro_form)
    return Inputs(float(U1), float(U2), float(U3), float(U4), float(gyro_residual(omega)), h)


# ---- Forces and torques ------------------------------------------------------------------


def gravity_earth(params) -> np.ndarray:
    """Gravitational force f_G^E = (0, 0, −m·g) in the E-frame, N (eq. 13)."""
    P = _as_parameters(params)
    return np.array([0.0, 0.0, -P.m * P.g])


def gravity_body(phi, theta, params) -> np.ndarray:
    """Gravitational force in the B-frame, f_G^B = R^T·f_G^E, N, eq. (13).

    Written out: (m·g·sin θ, −m·g·cos θ·sin φ, −m·g·cos θ·cos φ).
    """
    P = _as_parameters(params)
    mg = P.m * P.g
    return np.array(
        [mg * np.sin(theta), -mg * np.cos(theta) * np.sin(phi), -mg * np.cos(theta) * np.cos(phi)]
    )


def rotor_angular_momentum(omega, Jtp, gyro_form=1) -> float:
    """Angular momentum h of the four rotors relative to the body, along Z_B, kg.m2/s.

    gyro_form 1: h = J_TP·Σ s_k·ω_k with the spins s_k of ROTOR_SPIN (eq. 20's).
    gyro_form 2: the spins that eq. (14) as printed implies, the opposite ones.
    """
    w = np.asarray(omega, dtype=float)
    h = Jtp * float(np.dot(ROTOR_SPIN, w))
    return h if gyro_form == 1 else -h


def gyroscopic_torque(omega_B, h) -> np.ndarray:
    """Gyroscopic torque of the rotors on the body, N.m, eq. (14): −ω^B × (0, 0, h).

    A rigid body carrying rotors of angular momentum h·e_z (constant relative to
    it) obeys d/dt(I·ω^B + h·e_z) + ω^B × (I·ω^B + h·e_z) = τ in its own frame,
    so the rotors add −ω^B × h·e_z = (−q·h, p·h, 0). With h = −J_TP·Ω (the spins
    of eq. 20) this is +J_TP·(ω^B × e_z)·Ω; eq. (14) as printed has the opposite
    sign. No Table 1 case can tell, since p·Ω = q·Ω = 0 in all of them.
    """
    p, q, _ = omega_B
    return np.array([-q * h, p * h, 0.0])


def angular_acceleration(omega_B, inputs: Inputs, P: Parameters) -> np.ndarray:
    """ω̇^B from I·ω̇ = −ω^B × (I·ω^B) + τ_gyro + (U2, U3, U4), eqs. (10), (24)."""
    inertia = np.array([P.Ixx, P.Iyy, P.Izz])
    torque = (
        -_cross(omega_B, inertia * omega_B)
        + gyroscopic_torque(omega_B, inputs.h)
        + np.array([inputs.U2, inputs.U3, inputs.U4])
    )
    return torque / inertia


# ---- State layout and the three formulations ---------------------------------------------


class State(NamedTuple):
    """A state split into its parts; each part keeps any leading batch axes."""

    xi: np.ndarray  # (..., 3) position in E, m
    attitude: np.ndarray  # (..., 3) η in rad, or (..., 3, 3) R
    velocity: np.ndarray  # (..., 3) v^B ("body", "rotation") or ξ̇ ("hybrid"), m/s
    omega_B: np.ndarray  # noqa: N815  (paper symbol ω^B) (..., 3) body rates, rad/s


STATE_NAMES = {
    "body": tuple("X Y Z phi theta psi u v w p q r".split()),
    "hybrid": vehicle.STATE_NAMES,
    "rotation": tuple("X Y Z R11 R12 R13 R21 R22 R23 R31 R32 R33 u v w p q r".split()),
}


def pack_state(xi, attitude, velocity, omega_B) -> np.ndarray:
    """Flat state [ξ, attitude (η, or R row by row), velocity, ω^B]."""
    return np.concatenate([np.ravel(xi), np.ravel(attitude), np.ravel(velocity), np.ravel(omega_B)])


def unpack_state(x) -> State:
    """Inverse of `pack_state`; x has shape (..., 12) for η or (..., 18) for R."""
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    if n == 12:
        attitude = x[..., 3:6]
    elif n == 18:
        attitude = x[..., 3:12].reshape(x.shape[:-1] + (3, 3))
    else:
        raise ValueError(f"a state has 12 or 18 entries, got {n}")
    return State(x[..., 0:3], attitude, x[..., n - 6 : n - 3], x[..., n - 3 : n])


def body_derivative(x, inputs: Inputs, P: Parameters) -> np.ndarray:
    """Time derivative of the "body" state, eqs. (3)-(8) and (24).

    ξ̇ = R·v^B, η̇ = T·ω^B, v̇^B = −ω^B × v^B + f_G^B/m + (0, 0, U1/m).
    """
    xi, (phi, theta, psi), v_B, omega_B = unpack_state(x)
    R = rotation_matrix(phi, theta, psi)
    T = euler_rate_matrix(phi, theta)
    v_B_dot = (
        -_cross(omega_B, v_B)
        + gravity_body(phi, theta, P) / P.m
        + np.array([0.0, 0.0, inputs.U1 / P.m])
    )
    return pack_state(R @ v_B, T @ omega_B, v_B_dot, angular_acceleration(omega_B, inputs, P))


def hybrid_derivative(x, inputs: Inputs, P: Parameters) -> np.ndarray:
    """Time derivative of the "hybrid" state, eqs. (8), (25)-(27).

    ξ̈ = R·(0, 0, U1/m) − (0, 0, g), η̇ = T·ω^B, same angular dynamics as eq. (24).
    """
    xi, (phi, theta, psi), xi_dot, omega_B = unpack_state(x)
    R = rotation_matrix(phi, theta, psi)
    T = euler_rate_matrix(phi, theta)
    xi_ddot = R[:, 2] * (inputs.U1 / P.m) - np.array([0.0, 0.0, P.g])
    return pack_state(xi_dot, T @ omega_B, xi_ddot, angular_acceleration(omega_B, inputs, P))


def rotation_derivative(x, inputs: Inputs, P: Parameters) -> np.ndarray:
    """Time derivative of the "rotation" state: the body model with R as attitude.

    ξ̇ = R·v^B (eq. 3), Ṙ = R·S(ω^B), v̇^B = −ω^B × v^B + R^T·f_G^E/m + (0, 0, U1/m)
    (eqs. 13, 24), same angular dynamics.
    """
    xi, R, v_B, omega_B = unpack_state(x)
    v_B_dot = (
        -_cross(omega_B, v_B) + R.T @ gravity_earth(P) / P.m + np.array([0.0, 0.0, inputs.U1 / P.m])
    )
    return pack_state(R @ v_B, R @ skew(omega_B), v_B_dot, angular_acceleration(omega_B, inputs, P))


DERIVATIVES = {
    "body": body_derivative,
    "hybrid": hybrid_derivative,
    "rotation": rotation_derivative,
}


def specific_force(formulation: str, x, inputs: Inputs, params) -> np.ndarray:
    """Specific force f^B = R^T·(ξ̈ − g^E), m/s2, g^E = (0, 0, −g) (eq. 13): what an ideal
    accelerometer at the centre of gravity reads, hover (0, 0, g), free fall 0.

    ξ̈ is taken from the formulation's own derivative: eq. (27) gives it directly; eqs. (3)
    and (24) give it as d(R·v^B)/dt = R·(v̇^B + ω^B × v^B).
    """
    P = _as_parameters(params)
    _check_choice("formulation", formulation, FORMULATIONS)
    dx = DERIVATIVES[formulation](x, inputs, P)
    _, attitude, velocity, omega_B = unpack_state(x)
    R = attitude if formulation == "rotation" else rotation_matrix(*attitude)
    velocity_dot = unpack_state(dx).velocity
    if formulation == "hybrid":
        xi_ddot = velocity_dot
    else:
        xi_ddot = R @ (velocity_dot + _cross(omega_B, velocity))
    return R.T @ (xi_ddot - np.array([0.0, 0.0, -P.g]))


# ---- Simulation --------------------------------------------------------------------------

_POSE = ("X", "Y", "Z", "phi", "theta", "psi")
_BODY_VELOCITY = ("u", "v", "w")
_EARTH_VELOCITY = ("Xdot", "Ydot", "Zdot")
_RATES = ("p", "q", "r")


def initial_state(formulation: str, initial: Mapping[str, float] | None = None) -> np.ndarray:
    """Packed initial state from named values; names not given are zero.

    Accepts X, Y, Z, phi, theta, psi, p, q, r and either the body velocity
    u, v, w or the earth velocity Xdot, Ydot, Zdot (converted with R as needed).
    """
    _check_choice("formulation", formulation, FORMULATIONS)
    initial = dict(initial or {})
    allowed = set(_POSE + _BODY_VELOCITY + _EARTH_VELOCITY + _RATES)
    unknown = sorted(set(initial) - allowed)
    if unknown:
        raise ValueError(f"unknown initial values {unknown}; allowed: {sorted(allowed)}")
    if set(initial) & set(_BODY_VELOCITY) and set(initial) & set(_EARTH_VELOCITY):
        raise ValueError("give the initial velocity either as u, v, w or as Xdot, Ydot, Zdot")

    def vector(names):
        return np.array([float(initial.get(name, 0.0)) for name in names])

    xi, eta, omega_B = vector(_POSE[:3]), vector(_POSE[3:]), vector(_RATES)
    R = rotation_matrix(*eta)
    if set(initial) & set(_EARTH_VELOCITY):
        xi_dot = vector(_EARTH_VELOCITY)
        v_B = R.T @ xi_dot
    else:
        v_B = vector(_BODY_VELOCITY)
        xi_dot = R @ v_B
    if formulation == "body":
        return pack_state(xi, eta, v_B, omega_B)
    if formulation == "hybrid":
        return pack_state(xi, eta, xi_dot, omega_B)
    return pack_state(xi, R, v_B, omega_B)


def _check_choice(what, value, choices):
    if value not in choices:
        raise ValueError(f"{what} must be one of {choices}, got {value!r}")


def _positive_finite(what, value) -> float:
    return positive_number(what, value, error=ValueError, unit="s")


def number_of_substeps(step: float, internal_step: float) -> int:
    """Equal RK4 sub-steps per communication step, none longer than internal_step."""
    return max(1, math.ceil(step / internal_step * (1.0 - _SUBSTEP_SLACK)))


def _rpm_per_interval(schedule, n_intervals: int) -> np.ndarray:
    rpm = np.asarray(schedule, dtype=float)
    if rpm.shape == (4,):
        rpm = np.broadcast_to(rpm, (n_intervals, 4))
    elif rpm.ndim != 2 or rpm.shape[1] != 4:
        raise ValueError(f"schedule must have shape (4,) or (K, 4), got {rpm.shape}")
    elif rpm.shape[0] != n_intervals:
        raise ValueError(
            f"schedule has {rpm.shape[0]} rows but the run has {n_intervals}"
            " communication intervals"
        )
    if not np.all(np.isfinite(rpm)):
        raise ValueError("schedule must be finite")
    return rpm


def rk4(f, x, h, n_sub):
    """n_sub classical RK4 steps of length h for the autonomous ODE ẋ = f(x)."""
    for _ in range(n_sub):
        k1 = f(x)
        k2 = f(x + (0.5 * h) * k1)
        k3 = f(x + (0.5 * h) * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def simulate(
    schedule,
    params,
    *,
    stop_time: float,
    step: float,
    formulation: str = "body",
    method: str = "rk4",
    internal_step: float = 1e-3,
    initial: Mapping[str, float] | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> dict[str, np.ndarray]:
    """Simulate the model with rotor speeds held constant over each communication interval.

    schedule: four rpm held for the whole run, or an array (K, 4) of rpm, row k
        applied on [t_k, t_k+1) with t_k = k·step; K must equal stop_time/step.
    method: "rk4" (classical RK4, ceil(step/internal_step) equal sub-steps per
        interval) or "solve_ivp" (scipy DOP853 with rtol/atol, restarted at every
        communication point, so it never steps across a change of input).
    Returns a dict keyed by OUTPUT_NAMES of arrays with one row per
    communication point t_k (k = 0..K); angles in rad, φ and ψ wrapped to
    (−π, π]. U at row k comes from the rpm of interval k; the last row repeats
    the last interval.
    """
    P = _as_parameters(params)
    _check_choice("formulation", formulation, FORMULATIONS)
    _check_choice("method", method, METHODS)
    step = _positive_finite("step", step)
    stop_time = _positive_finite("stop_time", stop_time)
    n_intervals = round(stop_time / step)
    if n_intervals < 1 or abs(stop_time / step - n_intervals) > _STOP_TIME_SLACK:
        raise ValueError(f"stop_time {stop_time} is not a whole number of steps {step}")
    rpm = _rpm_per_interval(schedule, n_intervals)
    derivative = DERIVATIVES[formulation]

    states = np.empty((n_intervals + 1, len(STATE_NAMES[formulation])))
    states[0] = initial_state(formulation, initial)
    if method == "rk4":
        n_sub = number_of_substeps(step, _positive_finite("internal_step", internal_step))
        h = step / n_sub
    for k in range(n_intervals):
        inputs = inputs_from_rpm(rpm[k], P)

        def f(x, inputs=inputs):
            return derivative(x, inputs, P)

        if method == "rk4":
            states[k + 1] = rk4(f, states[k], h, n_sub)
        else:
            from scipy.integrate import solve_ivp  # scipy only for this method

            solution = solve_ivp(
                lambda t, x: f(x),
                (k * step, (k + 1) * step),
                states[k],
                method="DOP853",
                rtol=rtol,
                atol=atol,
            )
            if not solution.success:
                raise RuntimeError(f"solve_ivp failed on interval {k}: {solution.message}")
            states[k + 1] = solution.y[:, -1]

    rpm_rows = np.vstack([rpm, rpm[-1:]])
    return outputs_from_states(formulation, states, rpm_rows, P, np.arange(n_intervals + 1) * step)


def outputs_from_states(formulation, states, rpm_rows, params, time) -> dict[str, np.ndarray]:
    """Output table (OUTPUT_NAMES) from packed states and the rpm applied at each row."""
    P = _as_parameters(params)
    xi, attitude, velocity, omega_B = unpack_state(states)
    if formulation == "rotation":
        R = attitude
        phi, theta, psi = euler_from_rotation(R)
    else:
        phi, theta, psi = attitude[:, 0], attitude[:, 1], attitude[:, 2]
        R = rotation_matrix(phi, theta, psi)
        phi, psi = wrap_angle(phi), wrap_angle(psi)
    if formulation == "hybrid":
        xi_dot = velocity
        v_B = np.einsum("kji,kj->ki", R, xi_dot)  # R^T·ξ̇
    else:
        v_B = velocity
        xi_dot = np.einsum("kij,kj->ki", R, v_B)  # R·v^B
    U = np.stack(controls(omega_from_rpm(rpm_rows), P), axis=-1)
    blocks = {
        ("X", "Y", "Z"): xi,
        ("phi", "theta", "psi"): np.stack([phi, theta, psi], axis=-1),
        ("u", "v", "w"): v_B,
        ("Xdot", "Ydot", "Zdot"): xi_dot,
        ("p", "q", "r"): omega_B,
        ("U1", "U2", "U3", "U4"): U,
        ("qw", "qx", "qy", "qz"): quaternion_from_rotation(R),
    }
    columns = {"time": time}
    for names, block in blocks.items():
        columns.update(zip(names, np.moveaxis(block, -1, 0), strict=True))
    return {name: np.array(columns[name], dtype=float) for name in OUTPUT_NAMES}
