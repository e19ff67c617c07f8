"""The LQR about hover: weights, gain and the cruise speeds that bound how far a setpoint
step asks it to go at once (docs/control.md)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from quadfmu.control.shared import Setpoint, _Controller, measured_state, wrap_angle
from quadfmu.errors import OptionError
from quadfmu.model.linearization import linearize
from quadfmu.model.vehicle import vehicle


@dataclass(frozen=True)
class LQRWeights:
    """Bryson's rule: each weight is 1/(largest acceptable deviation)².

    Deviations from hover of the state X Y Z, phi theta psi, Xdot Ydot Zdot, p q r (m, rad,
    m/s, rad/s), and of the controls as the accelerations they cause: U1/m (m/s²) and
    U2/Ixx, U3/Iyy, U4/Izz (rad/s²). Weighing accelerations rather than newtons keeps one
    set of weights right for a 1 kg and a 30 g vehicle alike. See docs/control.md.
    """

    position: tuple[float, float, float] = (0.1, 0.1, 0.1)
    attitude: tuple[float, float, float] = (0.3, 0.3, 0.3)
    velocity: tuple[float, float, float] = (0.5, 0.5, 0.5)
    rates: tuple[float, float, float] = (2.0, 2.0, 2.0)
    accelerations: tuple[float, float, float, float] = (2.0, 13.0, 13.0, 1.6)

    def Q(self) -> np.ndarray:
        scale = np.array([*self.position, *self.attitude, *self.velocity, *self.rates])
        return np.diag(1.0 / scale**2)

    def R(self, params) -> np.ndarray:
        """R for controls in N and N.m: each acceleration times the mass or inertia."""
        P = vehicle(params)
        scale = np.asarray(self.accelerations, dtype=float) * [P.m, P.Ixx, P.Iyy, P.Izz]
        return np.diag(1.0 / scale**2)


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """K of u = −K·x minimising ∫(xᵀQx + uᵀRu) dt: K = R⁻¹·Bᵀ·S with S from the continuous
    algebraic Riccati equation AᵀS + SA − SBR⁻¹BᵀS + Q = 0."""
    S = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ S)


@dataclass(frozen=True)
class CruiseSpeeds:
    """The LQR's reference shaping: the speeds (m/s) at which it flies to a far setpoint.

    The position error the gain sees is cut back where the velocity it asks for exceeds them
    (`LQR.error`), so a setpoint of any distance is flown to at these speeds with the tilt
    and thrust of a small step. 1 m/s tilts the paper vehicle by about 20° on the way (the
    PID's max_tilt); 0.5 m/s vertically asks for at most ±0.4·m·g of extra thrust, inside
    the rotors' [0, 2·m·g]. docs/control.md derives both.
    """

    horizontal: float = 1.0
    vertical: float = 0.5

    def __post_init__(self):
        for name in ("horizontal", "vertical"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                    or not math.isfinite(value) or value <= 0.0:
                raise OptionError(f"cruise speed {name} must be a finite number > 0 m/s, "
                                  f"not {value!r}")


class LQR(_Controller):
    """U = U0 − K·e, K from the hover linearisation at the setpoint's yaw.

    e is the measured hybrid state x less the hover state x_s at the setpoint, as `error`
    shapes it: yaw error wrapped into (−π, π], horizontal errors turned into the frame of
    the gain's design, position errors cut back to the cruise speeds. U0 = (m·g, 0, 0, 0).
    The model is quadfmu.linearize at hover with inputs "U"; K is designed again whenever
    the setpoint's yaw changes (the position enters only through x_s). Then the mixer turns
    U into rpm.
    """

    def __init__(self, params="paper", *, setpoint: Setpoint | None = None,
                 weights: LQRWeights | None = None, cruise: CruiseSpeeds | None = None,
                 max_rpm: float | None = None):
        self.weights = weights if weights is not None else LQRWeights()
        self.cruise = cruise if cruise is not None else CruiseSpeeds()
        if not isinstance(self.cruise, CruiseSpeeds):
            raise OptionError(f"cruise must be CruiseSpeeds, not {type(cruise).__name__}")
        self._designed_for: float | None = None
        super().__init__(params, setpoint, max_rpm)
        self._design()

    def _setpoint_changed(self) -> None:
        self._design()

    def _design(self) -> None:
        psi = self.setpoint.psi
        if self._designed_for == psi:
            return
        self.model = linearize(self.parameters, trim={"psi": psi}, inputs="U")
        self.K = lqr_gain(self.model.A, self.model.B, self.weights.Q(),
                          self.weights.R(self.parameters))
        self._designed_for = psi

    def error(self, x: np.ndarray) -> np.ndarray:
        """The error the gain acts on at measured state x (fmu_src/core/ctrl_core.c lqr_error):
        x − x_s with the yaw error wrapped; the horizontal position and velocity errors
        turned by ψ_s − ψ, from the E-frame into the frame K was designed in, so that K tilts
        about the axes the vehicle has now; then the position error scaled down where the
        velocity it asks for, v_ref = −K_v⁻¹·K_p·e, exceeds the cruise speed (K_p, K_v: the
        position and velocity columns of the rows U2, U3, or U1 for Z)."""
        s, K = self.setpoint, self.K
        e = x - self.model.x0
        e[0:3] = x[0:3] - s.position
        e[5] = wrap_angle(x[5] - s.psi)
        c, sn = math.cos(-e[5]), math.sin(-e[5])
        for i in (0, 6):  # X Y, then Xdot Ydot
            ex, ey = e[i], e[i + 1]
            e[i], e[i + 1] = c * ex - sn * ey, sn * ex + c * ey
        a0 = K[1, 0] * e[0] + K[1, 1] * e[1]
        a1 = K[2, 0] * e[0] + K[2, 1] * e[1]
        det = K[1, 6] * K[2, 7] - K[1, 7] * K[2, 6]
        v0 = -(K[2, 7] * a0 - K[1, 7] * a1) / det
        v1 = -(K[1, 6] * a1 - K[2, 6] * a0) / det
        speed = math.hypot(v0, v1)
        if speed > self.cruise.horizontal:
            e[0] *= self.cruise.horizontal / speed
            e[1] *= self.cruise.horizontal / speed
        vz = abs(K[0, 2] * e[2] / K[0, 8])
        if vz > self.cruise.vertical:
            e[2] *= self.cruise.vertical / vz
        return e

    def __call__(self, t: float, outputs: Mapping[str, float]) -> tuple[float, ...]:
        return self._rpm(self.model.u0 - self.K @ self.error(measured_state(outputs)))
