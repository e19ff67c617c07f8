"""The vehicle's geometry in the paper's frames, and the one quaternion-order conversion.

Frames follow docs/conventions.md: the E-frame has Z up; the B-frame has X_B through
rotor 1 (front) and Y_B through rotor 4 (left), Z_B along the thrust. The '+' frame puts

    rotor 1 on +X_B (front), counter-clockwise seen from above
    rotor 2 on -Y_B (right), clockwise
    rotor 3 on -X_B (back),  counter-clockwise
    rotor 4 on +Y_B (left),  clockwise

each at distance l from the centre of gravity. The 'X' frame (the FMU's configuration 2)
turns every arm by 45 degrees counter-clockwise seen from above: rotor 1 front-left, 2
front-right, 3 back-right, 4 back-left, at (l/sqrt 2)(+-1, +-1), the geometry of the FMU's
X mixer (phys_mix in fmu_src/core/quad_physics.h).

Quaternions are scalar first, (qw, qx, qy, qz), as the FMU writes them and as viser takes
them. rerun wants (x, y, z, w): `wxyz_to_xyzw` is the only place that order changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadfmu.errors import OptionError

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
# The estimated vehicle (a GNC run's estimator.X .. qz) is drawn as a ghost of the true one,
# in the browser and in rerun: this opaque, the true vehicle seen through it.
GHOST_OPACITY = 0.35


# The FMU's `configuration` values and how far each turns the arms from the '+' frame's.
PLUS, CROSS = 1, 2
ARM_TURN = {PLUS: 0.0, CROSS: math.pi / 4}


def arm_turn(configuration) -> float:
    """The angle (rad, about Z_B) of a configuration's arms from the '+' frame's; a value the
    FMU does not know is refused by name."""
    try:
        return ARM_TURN[int(configuration)]
    except (KeyError, TypeError, ValueError):
        raise OptionError(f"parameter configuration must be 1 ('+') or 2 ('X'), not "
                          f"{configuration!r}") from None


def turn_about_z(points, angle: float) -> np.ndarray:
    """Points (..., 3) turned by `angle` (rad) about Z_B."""
    c, s = math.cos(angle), math.sin(angle)
    points = np.asarray(points, dtype=float)
    out = points.copy()
    out[..., 0] = c * points[..., 0] - s * points[..., 1]
    out[..., 1] = s * points[..., 0] + c * points[..., 1]
    return out


def rotor_positions_B(arm_length: float, configuration=PLUS) -> np.ndarray:
    """Rotor centres in the B-frame, shape (4, 3), rows in rotor order 1..4, m, for the
    FMU's configuration 1 ('+') or 2 ('X')."""
    plus = arm_length * np.array([r.direction for r in ROTORS], dtype=float)
    return turn_about_z(plus, arm_turn(configuration))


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
