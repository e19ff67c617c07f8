"""The model's frames and rotors against ArduPilot's: the one conversion between them.

The model (docs/conventions.md) flies in the E-frame, east-north-up (`X_E` east, `Y_E` north,
`Z_E` up), and the B-frame with `X_B` forward (rotor 1), `Y_B` left (rotor 4) and `Z_B` along
the thrust. ArduPilot's JSON backend takes NED (north, east, down) and the body frame FRD
(forward, right, down). The earth frames swap their first two axes and turn the third,
the body frames are half a turn about the first axis apart:

    P = [[0, 1, 0], [1, 0, 0], [0, 0, -1]],   v_NED = P v_E,   v_E = P v_NED,
    C = diag(1, -1, -1),                      v_FRD = C v_B,   v_B = C v_FRD,

each its own inverse, and the attitude R_NED_FRD = P R C. As quaternions P is half a turn
about (1, 1, 0)/sqrt(2) and C half a turn about x, so q_NED = (0, s, s, 0) q (0, 1, 0, 0)
with s = 1/sqrt(2): s (qw + qz, qx + qy, qx - qy, qw - qz), a map that is its own inverse
too. ArduPilot's yaw (clockwise from north seen from above) is 90 degrees - psi.

Rotors: ArduPilot's quad (FRAME_CLASS 1) in FRAME_TYPE 6, '+' with reversed spins
(AP_MotorsMatrix's MOTOR_FRAME_TYPE_PLUSREV), has motor 1 right (CW), 2 left (CW), 3 front
(CCW), 4 back (CCW): exactly the paper's spins (rotors 1 and 3, front and back, CCW; 2 and
4 CW). FRAME_TYPE 0, ArduPilot's usual '+', spins every rotor the other way and would turn
the vehicle the wrong way on a yaw command. So rotor k of the model takes servo
SERVO_OF_ROTOR[k] (0-based): rotor 1 (front) servo 3, rotor 2 (right) servo 1, rotor 3 (back)
servo 4, rotor 4 (left) servo 2.
"""

from __future__ import annotations

import math

# 0-based servo channel of rotors 1..4 in FRAME_CLASS 1, FRAME_TYPE 6.
SERVO_OF_ROTOR = (2, 0, 3, 1)
# The other way: 0-based rotor of ArduPilot's motors 1..4.
ROTOR_OF_MOTOR = tuple(SERVO_OF_ROTOR.index(c) for c in range(4))
ARDUPILOT_FRAME = {"FRAME_CLASS": 1, "FRAME_TYPE": 6}

# ArduPilot's motor output range (MOT_PWM_MIN, MOT_PWM_MAX in the shipped parameter file), us.
PWM_MIN = 1000.0
PWM_MAX = 2000.0

# Plain floats, not numpy: the bridge converts every frame (1200 a second of simulated
# time), where a numpy call on three numbers costs more than the arithmetic.


def e_to_ned(v_E) -> tuple[float, float, float]:
    """A vector of the E-frame (east, north, up) in NED: P of the module docstring."""
    return (float(v_E[1]), float(v_E[0]), -float(v_E[2]))


def ned_to_e(v_NED) -> tuple[float, float, float]:
    """A vector in NED in the E-frame. P is its own inverse."""
    return e_to_ned(v_NED)


def b_to_frd(v_B) -> tuple[float, float, float]:
    """A vector of the B-frame (forward, left, up) in FRD: C of the module docstring."""
    return (float(v_B[0]), -float(v_B[1]), -float(v_B[2]))


def frd_to_b(v_FRD) -> tuple[float, float, float]:
    """A vector in FRD in the B-frame. C is its own inverse."""
    return b_to_frd(v_FRD)


_HALF_SQRT2 = math.sqrt(0.5)


def quaternion_to_ned(q_EB) -> tuple[float, float, float, float]:
    """The attitude (qw, qx, qy, qz) of B in E as that of FRD in NED: P R C."""
    w, x, y, z = (float(c) for c in q_EB)
    s = _HALF_SQRT2
    return (s * (w + z), s * (x + y), s * (x - y), s * (w - z))


def quaternion_from_ned(q_NED) -> tuple[float, float, float, float]:
    """The attitude of FRD in NED as that of B in E (the same map: P R C is its own
    inverse up to the quaternion's sign)."""
    return quaternion_to_ned(q_NED)


def throttle_of_pwm(pwm: float) -> float:
    """ESC throttle in [0, 1] from one servo PWM (us), linear over [PWM_MIN, PWM_MAX]; a
    channel at 0 (never set) or below the range is 0."""
    return min(max((pwm - PWM_MIN) / (PWM_MAX - PWM_MIN), 0.0), 1.0)


def rotor_commands(pwm, max_rpm: float | None = None) -> list[float]:
    """The model's four inputs from ArduPilot's servo outputs (all channels, us): throttles
    1..4 (input_mode 2) or, with max_rpm, rotor speeds n1..n4 = throttle * max_rpm (rpm)."""
    throttle = [throttle_of_pwm(pwm[c]) for c in SERVO_OF_ROTOR]
    return throttle if max_rpm is None else [t * max_rpm for t in throttle]


def in_motor_order(rotor_values) -> tuple:
    """Four values of rotors 1..4 in the order of ArduPilot's motors 1..4."""
    return tuple(rotor_values[k] for k in ROTOR_OF_MOTOR)


def yaw_of_quaternion_ned(q_NED) -> float:
    """ArduPilot's yaw (rad, clockwise from north seen from above) of a NED attitude."""
    w, x, y, z = q_NED
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
