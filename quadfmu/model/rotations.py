"""Rotations of the paper: R of eq. (7) (Z-Y-X), T of eq. (8), the skew matrix, and the
conversions between Euler angles, R and the quaternion (docs/conventions.md). No vehicle
parameters here: the kinematics quadfmu.reference builds on."""

from __future__ import annotations

import numpy as np

# Below this value of cos θ the Euler angles are taken to be at gimbal lock
# (θ = ±90°): the entries of R that determine φ and ψ separately are then of
# the size of the rounding in R itself (about 1e-16 for an R built from angles,
# up to about 1e-13 for one integrated over a flight), so φ is set to 0 and
# the whole rotation about the vertical goes into ψ (docs/conventions.md).
GIMBAL_LOCK_COS = 1e-12


def _matrix(rows) -> np.ndarray:
    """3x3 matrix from nested rows of scalars or equally shaped arrays, as (..., 3, 3)."""
    M = np.array(rows, dtype=float)
    return np.moveaxis(M, (0, 1), (-2, -1)) if M.ndim > 2 else M


def rotation_matrix(phi, theta, psi) -> np.ndarray:
    """Rotation matrix R of eq. (7), R = Rz(ψ)·Ry(θ)·Rx(φ): B-frame -> E-frame.

    Angles in rad; array arguments give shape (..., 3, 3).
    """
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return _matrix(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def euler_rate_matrix(phi, theta) -> np.ndarray:
    """Transformation matrix T of eq. (8): η̇ = T·ω^B. Singular at θ = ±90°."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, tt = np.cos(theta), np.tan(theta)
    zero, one = np.zeros_like(cf), np.ones_like(cf)
    return _matrix(
        [
            [one, sf * tt, cf * tt],
            [zero, cf, -sf],
            [zero, sf / ct, cf / ct],
        ]
    )


def skew(a) -> np.ndarray:
    """Skew matrix S(a) with S(a)·x = a × x (used in Ṙ = R·S(ω^B))."""
    a1, a2, a3 = a
    return np.array([[0.0, -a3, a2], [a3, 0.0, -a1], [-a2, a1, 0.0]])


def _cross(a, b) -> np.ndarray:
    """a × b for two 3-vectors (np.cross is slow for single small vectors)."""
    a1, a2, a3 = a
    b1, b2, b3 = b
    return np.array([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1])


def wrap_angle(a):
    """Wrap angles (rad) into (−π, π]; values already inside are returned unchanged."""
    a = np.asarray(a, dtype=float)
    inside = (a > -np.pi) & (a <= np.pi)
    return np.where(inside, a, np.pi - np.mod(np.pi - a, 2.0 * np.pi))


def euler_from_rotation(R):
    """(phi, theta, psi) in rad of the Z-Y-X rotation R (eq. 7), shape (..., 3, 3).

    θ ∈ [−π/2, π/2], φ and ψ ∈ (−π, π]. Where cos θ < GIMBAL_LOCK_COS only ψ ∓ φ
    is defined: φ = 0 is reported and ψ carries the rotation about the vertical.
    """
    R = np.asarray(R, dtype=float)
    cos_theta = np.hypot(R[..., 0, 0], R[..., 1, 0])
    theta = np.arctan2(-R[..., 2, 0], cos_theta)
    locked = cos_theta < GIMBAL_LOCK_COS
    phi = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    # At θ = ±90° with φ = 0, R[0, 1] = −sin ψ and R[1, 1] = cos ψ.
    psi = np.where(
        locked,
        np.arctan2(-R[..., 0, 1], R[..., 1, 1]),
        np.arctan2(R[..., 1, 0], R[..., 0, 0]),
    )
    return wrap_angle(phi), theta, wrap_angle(psi)


def quaternion_from_rotation(R) -> np.ndarray:
    """Scalar-first unit quaternion (qw, qx, qy, qz) of R, shape (..., 4), qw >= 0.

    Shepperd's method: the largest of the four squared components is taken
    from the diagonal, the others from off-diagonal sums, which keeps the
    result accurate for every rotation. A quaternion with qw = 0 exactly is
    made unique by making its first non-zero component positive.
    """
    R = np.asarray(R, dtype=float)
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    trace = r00 + r11 + r22
    choice = np.argmax(np.stack([trace, r00, r11, r22], axis=-1), axis=-1)

    def from_pivot(four_squared, a, b, c):
        # four_squared = 4·(pivot component)²; a, b, c = 4·pivot·(other components)
        s = 0.5 / np.sqrt(np.maximum(four_squared, np.finfo(float).tiny))
        return 0.25 / s, a * s, b * s, c * s

    # One candidate per pivot, each reordered to (w, x, y, z); candidates whose
    # pivot is not the largest may be inaccurate and are discarded below.
    w0, x0, y0, z0 = from_pivot(1 + trace, r21 - r12, r02 - r20, r10 - r01)
    x1, w1, y1, z1 = from_pivot(1 + r00 - r11 - r22, r21 - r12, r01 + r10, r02 + r20)
    y2, w2, x2, z2 = from_pivot(1 - r00 + r11 - r22, r02 - r20, r01 + r10, r12 + r21)
    z3, w3, x3, y3 = from_pivot(1 - r00 - r11 + r22, r10 - r01, r02 + r20, r12 + r21)
    candidates = np.stack(
        [
            np.stack([w0, x0, y0, z0], axis=-1),
            np.stack([w1, x1, y1, z1], axis=-1),
            np.stack([w2, x2, y2, z2], axis=-1),
            np.stack([w3, x3, y3, z3], axis=-1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(candidates, choice[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    first_nonzero = np.argmax(q != 0.0, axis=-1)
    sign = np.sign(np.take_along_axis(q, first_nonzero[..., None], axis=-1))
    return q * sign


def rotation_from_quaternion(q) -> np.ndarray:
    """Rotation matrix of a scalar-first unit quaternion (qw, qx, qy, qz), shape (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return _matrix(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
