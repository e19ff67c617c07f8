"""The paper's controls U1..U4 from the four rotor speeds, and back (eqs. 16, 18-20).

    U1 = b·(ω1² + ω2² + ω3² + ω4²)        total thrust, N          (eq. 16)
    U2 = b·l·(ω4² − ω2²)                  roll torque, N.m         (eq. 18)
    U3 = b·l·(ω3² − ω1²)                  pitch torque, N.m        (eq. 19)
    U4 = d·(−ω1² + ω2² − ω3² + ω4²)       yaw torque, N.m          (eq. 20)

with ω_i = n_i·π/30 rad/s for n_i in rpm. The four equations are linear in the ω_i², so
they invert exactly; a set of U with no real rotor speeds (some ω_i² < 0) is reported,
not silently clipped, so the GUI can say which rotor would have to spin backwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RAD_S_PER_RPM = math.pi / 30.0


@dataclass(frozen=True)
class MixResult:
    """Rotor speeds for requested controls."""

    rpm: tuple[float, float, float, float]
    feasible: bool  # False when some ω_i² came out negative and was set to 0
    omega_squared: tuple[float, float, float, float]  # before clipping, (rad/s)²


def thrust_per_rotor(rpm, b: float) -> np.ndarray:
    """f_i = b·ω_i², N, for rotor speeds in rpm (the summands of eq. 16)."""
    omega = np.asarray(rpm, dtype=float) * RAD_S_PER_RPM
    return b * omega**2


def controls_from_rpm(rpm, *, b: float, l: float, d: float) -> np.ndarray:  # noqa: E741
    """(U1, U2, U3, U4) from (n1, n2, n3, n4) in rpm; the last axis holds the rotors."""
    w2 = (np.asarray(rpm, dtype=float) * RAD_S_PER_RPM) ** 2
    w1, w2_, w3, w4 = np.moveaxis(w2, -1, 0)
    return np.stack(
        [
            b * (w1 + w2_ + w3 + w4),
            b * l * (w4 - w2_),
            b * l * (w3 - w1),
            d * (-w1 + w2_ - w3 + w4),
        ],
        axis=-1,
    )


def rpm_from_controls(U, *, b: float, l: float, d: float) -> MixResult:  # noqa: E741
    """Inverts eqs. 16, 18-20: the rotor speeds (rpm) that produce U = (U1, U2, U3, U4).

    With s = U1/b, a = U2/(b·l), c = U3/(b·l), e = U4/d:
    ω2² + ω4² = (s + e)/2, ω1² + ω3² = (s − e)/2, ω4² − ω2² = a, ω3² − ω1² = c.
    """
    U1, U2, U3, U4 = (float(x) for x in U)
    s = U1 / b
    a = U2 / (b * l)
    c = U3 / (b * l)
    e = U4 / d
    even = (s + e) / 2.0  # ω2² + ω4²
    odd = (s - e) / 2.0  # ω1² + ω3²
    w_sq = ((odd - c) / 2.0, (even - a) / 2.0, (odd + c) / 2.0, (even + a) / 2.0)
    feasible = all(x >= 0.0 for x in w_sq)
    rpm = tuple(math.sqrt(max(x, 0.0)) / RAD_S_PER_RPM for x in w_sq)
    return MixResult(rpm=rpm, feasible=feasible, omega_squared=w_sq)
