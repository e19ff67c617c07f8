"""The cascaded PID: position loops over attitude loops (docs/control.md)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from quadfmu.control.shared import Setpoint, _Controller, measured_state, wrap_angle


@dataclass(frozen=True)
class LoopGains:
    """One loop's gains on error e and the measured rate: kp·e + ki·∫e − kd·rate.

    In accelerations: 1/s² (kp), 1/s³ (ki), 1/s (kd). Against wind-up the error is
    integrated only while |e| < integral_zone (m), so a far setpoint does not fill the
    integrator on the way, and |ki·∫e| is capped at integral_limit (m/s²). The attitude and
    yaw loops of CascadedPID use kp and kd only (rad/s² per rad, per rad/s).
    """

    kp: float
    kd: float
    ki: float = 0.0
    integral_limit: float = 0.0
    integral_zone: float = 0.0

    @classmethod
    def from_poles(cls, omega_n: float, zeta: float, **integral) -> LoopGains:
        """PD gains that place a double integrator's poles at s² + 2ζω_n·s + ω_n²; the
        keywords ki, integral_limit and integral_zone pass through."""
        return cls(kp=omega_n**2, kd=2.0 * zeta * omega_n, **integral)

    @classmethod
    def from_triple_pole(cls, omega: float, **limits) -> LoopGains:
        """PID gains that put all three poles of a double integrator at s = −ω:
        (s + ω)³ = s³ + kd·s² + kp·s + ki. The keywords integral_limit and integral_zone
        pass through."""
        return cls(kp=3.0 * omega**2, kd=3.0 * omega, ki=omega**3, **limits)


@dataclass(frozen=True)
class PIDGains:
    """Gains of the cascade (docs/control.md says how they were chosen).

    Outer loops (position and altitude): PID with all three closed-loop poles of the double
    integrator at s = −1.5 rad/s, (s + 1.5)³ = s³ + kd·s² + kp·s + ki, integrating only
    within 5 cm of the setpoint. Inner loops (attitude): PD at ω_n = 10 rad/s, ζ = 0.8,
    about seven times faster than the outer loops, so that they see the attitude follow its
    setpoint at once, and still sixty times slower than a 100 Hz communication rate. Yaw:
    PD at 3 rad/s, ζ = 1, slow because the rotors' drag torque gives little yaw authority
    (d/(b·l) = 0.18 with the paper's set).
    """

    horizontal: LoopGains = field(default_factory=lambda: LoopGains.from_triple_pole(
        1.5, integral_limit=1.0, integral_zone=0.05))
    vertical: LoopGains = field(default_factory=lambda: LoopGains.from_triple_pole(
        1.5, integral_limit=2.0, integral_zone=0.05))
    attitude: LoopGains = field(default_factory=lambda: LoopGains.from_poles(10.0, 0.8))
    yaw: LoopGains = field(default_factory=lambda: LoopGains.from_poles(3.0, 1.0))
    max_tilt: float = math.radians(20.0)  # rad, limit on the roll and pitch setpoints


class CascadedPID(_Controller):
    """Position → attitude → torques, and altitude → thrust, then the mixer to rpm.

    Outer loops (E-frame): a = kp·(ξ_s − ξ) + ki·∫(ξ_s − ξ) − kd·ξ̇ is the acceleration wanted.
    Its horizontal part sets the thrust direction: with f = (a_X, a_Y, g + a_Z) turned by −ψ
    into the yaw frame, f' = Rz(ψ)ᵀ·f, the Z-Y-X angles that point e3 of the body along f are
    θ_s = atan2(f'_x, f'_z), φ_s = atan2(−f'_y, √(f'_x² + f'_z²)) (eq. 7), each clipped to
    max_tilt. U1 = m·(g + a_Z)/(cos φ·cos θ) keeps the vertical thrust whatever the tilt.
    Inner loops (B-frame): U2 = Ixx·(kp·(φ_s − φ) − kd·p), likewise U3 with θ, Iyy, q and
    U4 with the wrapped yaw error, Izz, r. The derivative acts on the measurement, never on
    the error, so a new setpoint does not kick.
    """

    def __init__(self, params="paper", *, setpoint: Setpoint | None = None,
                 gains: PIDGains | None = None, max_rpm: float | None = None):
        self.gains = gains if gains is not None else PIDGains()
        super().__init__(params, setpoint, max_rpm)

    def reset(self) -> None:
        super().reset()
        self._t_last: float | None = None
        self._integral = np.zeros(3)  # ∫(ξ_s − ξ) dt, m.s
        self.attitude_setpoint = (0.0, 0.0)  # (φ_s, θ_s) of the last call, rad

    def __call__(self, t: float, outputs: Mapping[str, float]) -> tuple[float, ...]:
        x = measured_state(outputs)
        P, G, s = self.parameters, self.gains, self.setpoint
        xi, (phi, theta, psi), xi_dot, (p, q, r) = x[0:3], x[3:6], x[6:9], x[9:12]
        dt = 0.0 if self._t_last is None else max(float(t) - self._t_last, 0.0)
        self._t_last = float(t)

        error = s.position - xi
        loops = (G.horizontal, G.horizontal, G.vertical)
        a = np.empty(3)
        for i, gains in enumerate(loops):
            integral = 0.0
            if gains.ki:
                if abs(error[i]) < gains.integral_zone:
                    self._integral[i] += error[i] * dt
                limit = gains.integral_limit / gains.ki
                self._integral[i] = float(np.clip(self._integral[i], -limit, limit))
                integral = gains.ki * self._integral[i]
            a[i] = gains.kp * error[i] + integral - gains.kd * xi_dot[i]

        # Thrust direction in the yaw frame, then the attitude that points e3 along it.
        fz = max(P.g + a[2], 0.1 * P.g)  # never ask to point the thrust downwards
        cp, sp = math.cos(psi), math.sin(psi)
        fx, fy = cp * a[0] + sp * a[1], -sp * a[0] + cp * a[1]
        theta_s = float(np.clip(math.atan2(fx, fz), -G.max_tilt, G.max_tilt))
        phi_s = float(np.clip(math.atan2(-fy, math.hypot(fx, fz)), -G.max_tilt, G.max_tilt))
        self.attitude_setpoint = (phi_s, theta_s)

        U1 = P.m * fz / max(math.cos(phi) * math.cos(theta), 0.5)
        att, yaw = G.attitude, G.yaw
        U2 = P.Ixx * (att.kp * (phi_s - phi) - att.kd * p)
        U3 = P.Iyy * (att.kp * (theta_s - theta) - att.kd * q)
        U4 = P.Izz * (yaw.kp * wrap_angle(s.psi - psi) - yaw.kd * r)
        return self._rpm(np.array([U1, U2, U3, U4]))
