"""Closed-loop flight for the live viewer: a controller of quadfmu.control flies the FMU
toward a target the GUI's sliders set (position X, Y, altitude Z and yaw ψ).

The controller does not see the target itself but a setpoint that moves toward it at a
bounded speed (SETPOINT_SPEED, YAW_RATE), the same in simulated time however fast the
flight runs. The LQR is a regulator for holding hover: handed a 5 m jump it saturates
every rotor and tumbles, and handed a yaw far from its own it mixes up its roll and pitch
axes (its gain is designed at the setpoint's yaw). Moved along a ramp it flies anywhere.

Engaging the loop is bumpless: the controller's integrators and counters are reset and
the setpoint and target start at the vehicle's position and yaw, so the controller's
first command is a hover correction for the velocity and tilt the vehicle has, not a jump.

That correction is only small near hover. Engaged while the vehicle flies off at a few
m/s (a paper case left running for five seconds: 8.6 m/s at 30° of roll) the LQR asks
torques far beyond the rotors and tumbles, and the PID's 20° tilt limit still brakes it.
So outside the hover envelope (CATCH_SPEED, CATCH_TILT, CATCH_RATE) a PID brakes the
vehicle to a stop, its setpoint riding on the vehicle (pure damping, no pull back yet), and
once the vehicle is slow and level (HOLD_SPEED, HOLD_TILT, HOLD_RATE) the chosen
controller takes over, reset, with the setpoint at the vehicle and moving from there to
the target.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from quadfmu.control.lqr import LQR
from quadfmu.control.pid import CascadedPID
from quadfmu.control.shared import Setpoint, checked_setpoint, wrap_angle
from quadfmu.model import reference

CONTROLLERS = ("LQR", "PID")  # the first is the default

# How fast the setpoint moves toward the target, m/s along the straight line between them.
# 1 m/s is what the LQR follows with its tilt well inside the rotors' limits (a ramp error
# of Kv/Kp·v ≈ 0.5 m on the paper set: 1.083/2.010 s times 1 m/s).
SETPOINT_SPEED = 1.0
# How fast the setpoint's yaw turns toward the target, rad/s.
YAW_RATE = math.radians(45.0)
# The LQR solves its Riccati equation again (≈ 17 ms on this 2-core machine) whenever its
# setpoint's yaw changes, so the turning yaw reaches the controller in steps of this size,
# rad: nine redesigns a second at YAW_RATE, and roll and pitch axes at most 5° off.
YAW_STEP = math.radians(5.0)

# The hover envelope. Beyond any of these the PID catches the vehicle (the LQR, engaged at
# rest, recovers from 2 m/s and from 60° of tilt, but not from 3 m/s), ...
CATCH_SPEED = 2.0  # m/s, |(Xdot, Ydot, Zdot)|
CATCH_TILT = math.radians(45.0)  # rad, angle between Z_B and Z_E
CATCH_RATE = 4.0  # rad/s, |(p, q, r)|
# ... and within all of these it hands the vehicle to the chosen controller.
HOLD_SPEED = 0.5  # m/s
HOLD_TILT = math.radians(10.0)  # rad
HOLD_RATE = 1.0  # rad/s


def vehicle_parameters(parameters: Mapping[str, float]) -> dict[str, float]:
    """The vehicle parameters quadfmu.control takes, out of a flight's parameters (which
    may carry others the FMU has, such as drag or rotor constants)."""
    return {name: float(parameters[name]) for name in reference.PARAMETER_UNITS}


class ClosedLoop:
    """A controller (LQR or PID) flying toward `target` through a rate-limited setpoint.

    Called as `loop(t, outputs) -> (n1, n2, n3, n4)` once per communication step of
    length `step`: it moves the setpoint one step toward the target and asks the
    controller for the rotor speeds to hold over the step.
    """

    def __init__(self, parameters: Mapping[str, float], *, step: float) -> None:
        self.vehicle = vehicle_parameters(parameters)
        self.step = float(step)
        self._name = CONTROLLERS[0]
        self._controllers: dict[str, LQR | CascadedPID] = {}
        self._target = Setpoint()
        self._position = np.zeros(3)  # the ramped setpoint, E-frame, m
        self._psi = 0.0  # the ramped yaw, rad
        self._catcher = CascadedPID(self.vehicle)
        self.catching = False  # the PID is braking the vehicle into the hover envelope

    @property
    def name(self) -> str:
        """The chosen controller, one of CONTROLLERS (`select` changes it)."""
        return self._name

    @property
    def controller(self) -> LQR | CascadedPID:
        """The chosen controller (built on first use: the LQR solves a Riccati equation)."""
        if self._name not in self._controllers:
            kind = {"LQR": LQR, "PID": CascadedPID}[self._name]
            self._controllers[self._name] = kind(self.vehicle, setpoint=self.setpoint)
        return self._controllers[self._name]

    @property
    def flying(self) -> LQR | CascadedPID:
        """The controller whose commands the last call returned: the catching PID or the
        chosen one."""
        return self._catcher if self.catching else self.controller

    @property
    def target(self) -> Setpoint:
        """Where the vehicle is to go (the GUI's sliders)."""
        return self._target

    @target.setter
    def target(self, value: Setpoint) -> None:
        checked_setpoint(value, "target")
        self._target = Setpoint(X=value.X, Y=value.Y, Z=value.Z, psi=wrap_angle(value.psi))

    @property
    def setpoint(self) -> Setpoint:
        """Where the controller is told to hover now (on its way to the target)."""
        X, Y, Z = (float(v) for v in self._position)
        return Setpoint(X=X, Y=Y, Z=Z, psi=wrap_angle(self._psi))

    def engage(self, outputs: Mapping[str, float], name: str | None = None) -> Setpoint:
        """Takes over at the vehicle's state (outputs at the current step): target and
        setpoint at its position and yaw, the controller reset. Returns the target."""
        if name is not None:
            self._check(name)
            self._name = name
        self.target = _here(outputs)
        self._take_over(outputs)
        self.catching = False
        return self.target

    def _take_over(self, outputs: Mapping[str, float]) -> None:
        """The chosen controller, reset, with the setpoint at the vehicle."""
        here = _here(outputs)
        self._position = here.position
        self._psi = here.psi
        ctrl = self.controller
        ctrl.setpoint = here
        ctrl.reset()

    def select(self, name: str) -> None:
        """Hands the flight to another controller, reset, at the same setpoint."""
        self._check(name)
        if name == self._name:
            return
        self._name = name
        ctrl = self.controller
        ctrl.setpoint = self._controller_setpoint(ctrl)
        ctrl.reset()

    @staticmethod
    def _check(name: str) -> None:
        if name not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, not {name!r}")

    def _controller_setpoint(self, ctrl) -> Setpoint:
        """The ramped setpoint with its yaw held at the controller's until it has turned
        YAW_STEP further or reached the target."""
        setpoint = self.setpoint
        psi = ctrl.setpoint.psi
        if abs(wrap_angle(setpoint.psi - psi)) >= YAW_STEP or setpoint.psi == self.target.psi:
            psi = setpoint.psi
        return Setpoint(X=setpoint.X, Y=setpoint.Y, Z=setpoint.Z, psi=psi)

    def advance(self) -> None:
        """Moves the setpoint one step toward the target."""
        goal = self.target.position
        gap = goal - self._position
        distance = float(np.linalg.norm(gap))
        most = SETPOINT_SPEED * self.step
        self._position = goal if distance <= most else self._position + gap * (most / distance)
        turn = wrap_angle(self.target.psi - self._psi)  # the shorter way round
        most = YAW_RATE * self.step
        self._psi = self.target.psi if abs(turn) <= most else self._psi + math.copysign(most, turn)

    def __call__(self, t: float, outputs: Mapping[str, float]) -> tuple[float, ...]:
        speed, tilt, rate = _motion(outputs)
        if not self.catching and (speed > CATCH_SPEED or tilt > CATCH_TILT or rate > CATCH_RATE):
            self.catching = True
            self._catcher.reset()
        if self.catching:
            if speed < HOLD_SPEED and tilt < HOLD_TILT and rate < HOLD_RATE:
                self.catching = False
                self._take_over(outputs)
            else:
                self._catcher.setpoint = _here(outputs)
                return self._catcher(t, outputs)
        self.advance()
        ctrl = self.controller
        wanted = self._controller_setpoint(ctrl)
        if wanted != ctrl.setpoint:
            ctrl.setpoint = wanted
        return ctrl(t, outputs)


def _here(outputs: Mapping[str, float]) -> Setpoint:
    """The vehicle's position and yaw as a setpoint."""
    return Setpoint(X=outputs["X"], Y=outputs["Y"], Z=outputs["Z"], psi=outputs["psi"])


def _motion(outputs: Mapping[str, float]) -> tuple[float, float, float]:
    """Speed (m/s), tilt of Z_B from Z_E (rad; cos = cos φ·cos θ by eq. 7) and body rate
    (rad/s) of the vehicle."""
    speed = math.hypot(outputs["Xdot"], outputs["Ydot"], outputs["Zdot"])
    cos_tilt = math.cos(outputs["phi"]) * math.cos(outputs["theta"])
    tilt = math.acos(max(-1.0, min(1.0, cos_tilt)))
    rate = math.hypot(outputs["p"], outputs["q"], outputs["r"])
    return speed, tilt, rate
