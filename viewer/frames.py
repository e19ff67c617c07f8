"""The vehicle's geometry in the paper's frames, and the one quaternion-order conversion.

Frames follow docs/conventions.md: the E-frame has Z up; the B-frame has X_B through
rotor 1 (front) and Y_B through rotor 4 (left), Z_B along the thrust. The '+' frame puts

    rotor 1 on +X_B (front), counter-clockwise seen from above
    rotor 2 on -Y_B (right), clockwise
    rotor 3 on -X_B (back),  counter-clockwise
    rotor 4 on +Y_B (left),  clockwise

each at distance l from the centre of gravity.

Quaternions are scalar first, (qw, qx, qy, qz), as the FMU writes them and as viser takes
them. rerun wants (x, y, z, w): `wxyz_to_xyzw` is the only place that order changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CCW = +1  # counter-clockwise seen from above: the rotor's angular velocity is along +Z_B
CW = -1  # clockwise seen from above


@dataclass(frozen=True)
class Rotor:
    """One propulsor of the '+' frame."""

    number: int  # 1..4, as in the paper
    direction: tuple[float, float, float]  # unit vector, CoG to the rotor axis, in the B-frame
    spin: int  # CCW or CW
    position: str  # front, right, back, left


ROTORS: tuple[Rotor, ...] = (
    Rotor(1, (1.0, 0.0, 0.0), CCW, "front"),
    Rotor(2, (0.0, -1.0, 0.0), CW, "right"),
    Rotor(3, (-1.0, 0.0, 0.0), CCW, "back"),
    Rotor(4, (0.0, 1.0, 0.0), CW, "left"),
)

# Colours by spin direction (RGB, 0-255), shared by the viser scene and the rerun recording.
SPIN_COLOURS: dict[int, tuple[int, int, int]] = {
    CCW: (255, 140, 0),  # orange
    CW: (0, 150, 255),  # sky blue
}
SPIN_NAMES = {CCW: "counter-clockwise", CW: "clockwise"}


def rotor_positions_B(arm_length: float) -> np.ndarray:
    """Rotor centres in the B-frame, shape (4, 3), rows in rotor order 1..4, m."""
    return arm_length * np.array([r.direction for r in ROTORS], dtype=float)


def wxyz_to_xyzw(q_wxyz) -> np.ndarray:
    """Reorders scalar-first quaternions (..., 4) to scalar-last, as rerun takes them.

    The only quaternion-order conversion in quadfmu (docs/conventions.md)."""
    q = np.asarray(q_wxyz, dtype=float)
    return q[..., [1, 2, 3, 0]]


def quaternion_from_euler(phi, theta, psi) -> np.ndarray:
    """Scalar-first unit quaternions (..., 4) of R = Rz(psi)·Ry(theta)·Rx(phi) (eq. 7)."""
    phi, theta, psi = (np.asarray(a, dtype=float) / 2.0 for a in (phi, theta, psi))
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.stack(
        [
            cp * ct * cf + sp * st * sf,
            cp * ct * sf - sp * st * cf,
            cp * st * cf + sp * ct * sf,
            sp * ct * cf - cp * st * sf,
        ],
        axis=-1,
    )


def rotate(q_wxyz, v) -> np.ndarray:
    """Rotates B-frame vectors v (..., 3) into the E-frame by scalar-first quaternions."""
    q = np.asarray(q_wxyz, dtype=float)
    w, u = q[..., :1], q[..., 1:]
    v = np.asarray(v, dtype=float)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
