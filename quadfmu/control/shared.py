"""What both controllers share: the setpoint, the mixer's limits (rotor speeds from
controls, yaw giving way first; the mixer itself is quadfmu.vehicle's), the measured state
and the controller base class."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadfmu.errors import OptionError
from quadfmu.model import reference
from quadfmu.model.vehicle import (
    RPM_PER_RAD_S,
    STATE_NAMES,
    hover_omega,
    omega_squared_from_controls,
    vehicle,
)

# Largest rotor speed a controller commands unless told otherwise, as a multiple of the
# hover speed: √2 gives a thrust-to-weight ratio of 2, a common (modest) figure for a
# camera quadcopter. It is an actuator limit of the controller's own until the vehicle
# parameters carry rotor speed limits.
DEFAULT_MAX_RPM_OVER_HOVER = math.sqrt(2.0)


@dataclass(frozen=True)
class Setpoint:
    """Where to hover: position in the E-frame (m) and yaw angle psi (rad)."""

    X: float = 0.0
    Y: float = 0.0
    Z: float = 0.0
    psi: float = 0.0

    def __post_init__(self):
        for name in ("X", "Y", "Z", "psi"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                    or not math.isfinite(value):
                raise OptionError(f"setpoint {name} must be a finite number, not {value!r}")
            object.__setattr__(self, name, float(value))

    @property
    def position(self) -> np.ndarray:
        return np.array([self.X, self.Y, self.Z])


def checked_setpoint(value, name: str = "setpoint") -> Setpoint:
    """`value` if it is a Setpoint; an OptionError naming `name` if not."""
    if not isinstance(value, Setpoint):
        raise OptionError(f"{name} must be a Setpoint, not {type(value).__name__}")
    return value


def rpm_from_controls(U, params="paper", *, max_rpm: float | None = None,
                      layout: str = "+") -> np.ndarray:
    """Rotor speeds n1..n4 (rpm) that give the controls U = (U1, U2, U3, U4).

    Solves eqs. (16), (18)-(20) for the squared rotor speeds::

        ω1² = U1/(4b) − U3/(2bl) − U4/(4d)      ω2² = U1/(4b) − U2/(2bl) + U4/(4d)
        ω3² = U1/(4b) + U3/(2bl) − U4/(4d)      ω4² = U1/(4b) + U2/(2bl) + U4/(4d)

    (layout 'X': see `omega_squared_from_controls`), clips each ω² to [0, ω_max²] (a rotor
    cannot spin backwards, nor faster than max_rpm; None means √2 times the hover speed),
    takes the root and converts to rpm. Inside the limits, `controls_from_omega_squared`
    (and quadfmu.reference.controls for '+') of the result gives U back.
    """
    P = vehicle(params)
    omega_max = _max_rpm(P, max_rpm) / RPM_PER_RAD_S
    omega_sq = omega_squared_from_controls(U, P, layout=layout)
    return np.sqrt(np.clip(omega_sq, 0.0, omega_max**2)) * RPM_PER_RAD_S


def limit_yaw(U, params="paper", *, max_rpm: float | None = None,
              layout: str = "+") -> np.ndarray:
    """U with the yaw torque U4 cut back, if it must be, until every ω² of the mixer lies
    in [0, ω_max²]: yaw gives way first, so that thrust and the roll and pitch torques are
    kept. (U4 moves ω1², ω3² by −U4/(4d) and ω2², ω4² by +U4/(4d); with U1..U3 alone out of
    range, U4 becomes 0 and the mixer's clip does the rest.)"""
    P = vehicle(params)
    U = np.array(U, dtype=float)
    base = omega_squared_from_controls((*U[:3], 0.0), P, layout=layout)
    top = (_max_rpm(P, max_rpm) / RPM_PER_RAD_S) ** 2
    sign = np.array([-1.0, 1.0, -1.0, 1.0])  # how U4/(4d) moves each ω²
    # 0 <= base + sign·y <= top for y = U4/(4d)
    low = np.max(np.where(sign > 0, -base, base - top))
    high = np.min(np.where(sign > 0, top - base, base))
    y = U[3] / (4.0 * P.d)
    if low > high:
        U[3] = 0.0
    elif y < low or y > high:
        U[3] = 4.0 * P.d * float(np.clip(y, low, high))
    return U


def measured_state(outputs: Mapping[str, float]) -> np.ndarray:
    """The hybrid state (X Y Z phi theta psi Xdot Ydot Zdot p q r) from the FMU's outputs."""
    try:
        return np.array([float(outputs[name]) for name in STATE_NAMES])
    except KeyError as exc:
        raise OptionError(
            f"the controller needs output {exc.args[0]!r}; it reads {', '.join(STATE_NAMES)}"
        ) from None


def wrap_angle(a: float) -> float:
    """a (rad) wrapped into (−π, π]."""
    return float(reference.wrap_angle(a))


def _max_rpm(P: reference.Parameters, max_rpm: float | None) -> float:
    hover = hover_omega(P) * RPM_PER_RAD_S
    if max_rpm is None:
        return DEFAULT_MAX_RPM_OVER_HOVER * hover
    value = float(max_rpm)
    if not math.isfinite(value) or value <= hover:
        raise OptionError(
            f"max_rpm = {max_rpm!r} must be finite and above the hover speed {hover:.1f} rpm"
        )
    return value


class _Controller:
    """What both controllers share: parameters, setpoint, rpm limit, reset, bookkeeping.

    Controls become rotor speeds through `limit_yaw` (yaw gives way first) and then
    `rpm_from_controls`. After each call, `last_controls` holds the U1..U4 asked for and
    `saturated_steps` counts the calls in which they could not be met within the rotor
    limits (the yaw torque was cut back or a rotor speed clipped).
    """

    def __init__(self, params, setpoint: Setpoint | None, max_rpm: float | None):
        self.parameters = vehicle(params)
        self.max_rpm = _max_rpm(self.parameters, max_rpm)
        self._setpoint = checked_setpoint(setpoint if setpoint is not None else Setpoint())
        self.reset()

    @property
    def setpoint(self) -> Setpoint:
        return self._setpoint

    @setpoint.setter
    def setpoint(self, value: Setpoint) -> None:
        self._setpoint = checked_setpoint(value)
        self._setpoint_changed()

    def _setpoint_changed(self) -> None:
        """What a controller does on a new setpoint (the LQR designs its gain for its yaw)."""

    def reset(self) -> None:
        """Forget everything learnt in a run (integrators, last time, counters)."""
        self.last_controls = np.array([self.parameters.m * self.parameters.g, 0.0, 0.0, 0.0])
        self.saturated_steps = 0

    def _rpm(self, U: np.ndarray) -> tuple[float, float, float, float]:
        P = self.parameters
        self.last_controls = U
        limited = limit_yaw(U, P, max_rpm=self.max_rpm)
        omega_sq = omega_squared_from_controls(limited, P)
        top = (self.max_rpm / RPM_PER_RAD_S) ** 2
        if limited[3] != U[3] or np.any(omega_sq < 0.0) or np.any(omega_sq > top):
            self.saturated_steps += 1
        return tuple(float(n) for n in rpm_from_controls(limited, P, max_rpm=self.max_rpm))
