"""Closed-loop controllers for the FMU: a cascaded PID and an LQR, each a callable
``ctrl(t, outputs) -> (n1, n2, n3, n4)`` that quadfmu.simulate calls every communication step.

    import quadfmu
    from quadfmu.control import LQR, Setpoint
    ctrl = LQR("paper", setpoint=Setpoint(Z=1.0))
    result = quadfmu.simulate(ctrl, stop_time=5.0, initial={"Z": 1.0, "Xdot": 0.5})

Both read the measured state from the FMU's outputs X Y Z phi theta psi Xdot Ydot Zdot p q r
(the hybrid state of eq. 27), compute the controls U1..U4 (eqs. 16, 18-20) and turn them into
rotor speeds with `rpm_from_controls`, the paper's mixer solved for ω². Gains belong to the
controller, not to the vehicle: the vehicle parameters (mass, inertia, b, l, d) only convert
the gains' accelerations into forces and torques and the controls into rotor speeds. The
guide is docs/control.md.

With motors and battery (input_mode 2) the FMU takes throttles, not rotor speeds: wrap
either controller in `Throttled` (quadfmu.motors), which turns its speeds into throttles
through the inverse motor model at the measured V_batt::

    ctrl = Throttled(LQR("f450", setpoint=Setpoint(Z=1.0)), "f450")
    result = quadfmu.simulate(throttle=ctrl, parameter_set="f450", stop_time=5.0)
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from quadfmu import reference
from quadfmu.errors import OptionError
from quadfmu.inputs import check_controller_output
from quadfmu.linearization import linearize
from quadfmu.motors import Throttled as Throttled  # input_mode 2: see the module docstring
from quadfmu.vehicle import LAYOUTS as LAYOUTS
from quadfmu.vehicle import RPM_PER_RAD_S, hover_omega, vehicle
from quadfmu.vehicle import STATE_NAMES as STATE_NAMES  # the measured state, in this order
from quadfmu.vehicle import X_ARM as X_ARM
from quadfmu.vehicle import controls_from_omega_squared as controls_from_omega_squared
from quadfmu.vehicle import layout_of as layout_of
from quadfmu.vehicle import omega_squared_from_controls as omega_squared_from_controls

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


# ---- the mixer's limits and the measured state (the mixer: quadfmu.vehicle) ---------------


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
        self._setpoint = setpoint if setpoint is not None else Setpoint()
        if not isinstance(self._setpoint, Setpoint):
            raise OptionError(f"setpoint must be a Setpoint, not {type(setpoint).__name__}")
        self.reset()

    @property
    def setpoint(self) -> Setpoint:
        return self._setpoint

    @setpoint.setter
    def setpoint(self, value: Setpoint) -> None:
        if not isinstance(value, Setpoint):
            raise OptionError(f"setpoint must be a Setpoint, not {type(value).__name__}")
        self._setpoint = value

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


# ---- cascaded PID --------------------------------------------------------------------------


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


# ---- LQR -----------------------------------------------------------------------------------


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

    @property
    def setpoint(self) -> Setpoint:
        return self._setpoint

    @setpoint.setter
    def setpoint(self, value: Setpoint) -> None:
        _Controller.setpoint.fset(self, value)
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
        """The error the gain acts on at measured state x (fmu_src/ctrl_core.c lqr_error):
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


# ---- the controllers' defaults as QuadController.fmu's parameters ------------------------


def fmu_parameter_defaults() -> dict[str, float]:
    """The default gains, weights and rotor limit of these controllers under the names of
    QuadController.fmu's parameters (fmu_src/controller.toml's "control" start values), so
    that the FMU and this module fly the same controller by default."""
    w, G = LQRWeights(), PIDGains()
    deviations = (*w.position, *w.attitude, *w.velocity, *w.rates)
    values = {f"lqr_dev_{name}": dev for name, dev in zip(STATE_NAMES, deviations, strict=True)}
    values.update({f"lqr_dev_U{k}": a for k, a in enumerate(w.accelerations, start=1)})
    for loop, gains in (("xy", G.horizontal), ("z", G.vertical)):
        for name in ("kp", "kd", "ki", "integral_limit", "integral_zone"):
            values[f"pid_{loop}_{name}"] = getattr(gains, name)
    for loop, gains in (("att", G.attitude), ("yaw", G.yaw)):
        values[f"pid_{loop}_kp"], values[f"pid_{loop}_kd"] = gains.kp, gains.kd
    values["max_tilt"] = G.max_tilt
    values["lqr_cruise_xy"], values["lqr_cruise_z"] = CruiseSpeeds().horizontal, \
        CruiseSpeeds().vertical
    # DEFAULT_MAX_RPM_OVER_HOVER = √2: thrust grows with ω², so the FMU's sqrt(2.0) gives it.
    values["thrust_to_weight"] = 2.0
    return {name: float(v) for name, v in values.items()}


# ---- the same loop around the reference model ----------------------------------------------


def closed_loop_reference(
    controller,
    *,
    stop_time: float,
    step: float = 0.01,
    params="paper",
    initial: Mapping[str, float] | None = None,
    force_E=None,
    internal_step: float = 1e-3,
) -> dict[str, np.ndarray]:
    """Closes the loop around quadfmu.reference (hybrid formulation, eq. 27) as
    quadfmu.simulate does around the FMU: `controller(t_k, outputs)` at every communication
    point, its rpm held over the step, RK4 in equal sub-steps no longer than internal_step.

    force_E, if given, is f(t) -> (Fx, Fy, Fz), an external force in N in the E-frame added
    to the translational dynamics (ξ̈ += F/m) and held over each step, as the FMU takes it
    through its inputs Fx_E, Fy_E, Fz_E. Returns the columns of
    quadfmu.reference.OUTPUT_NAMES plus n1..n4, rows as in quadfmu.simulate (the row at t_k
    holds the state at t_k and the rpm applied over the step that ended there; at t_0, those
    of the first step).
    """
    P = vehicle(params)
    n_steps = round(stop_time / step)
    if n_steps < 1 or abs(stop_time / step - n_steps) > 1e-9:
        raise OptionError(f"stop_time {stop_time} is not a whole number of steps {step}")
    n_sub = reference.number_of_substeps(step, internal_step)
    h = step / n_sub
    time = np.arange(n_steps + 1) * step
    states = np.empty((n_steps + 1, 12))
    states[0] = reference.initial_state("hybrid", initial)
    rpm = np.empty((n_steps, 4))
    for k in range(n_steps):
        outputs = _reference_outputs(states[k], rpm[k - 1] if k else None, P)
        t = float(time[k])
        rpm[k] = check_controller_output(controller(t, outputs), t)
        inputs = reference.inputs_from_rpm(rpm[k], P)
        push = np.zeros(12)
        if force_E is not None:
            push[6:9] = np.asarray(force_E(t), dtype=float) / P.m

        def f(x, inputs=inputs, push=push):
            return reference.hybrid_derivative(x, inputs, P) + push

        states[k + 1] = reference.rk4(f, states[k], h, n_sub)
    rows = np.vstack([rpm[:1], rpm])
    out = reference.outputs_from_states("hybrid", states, rows, P, time)
    out.update({f"n{i + 1}": rows[:, i] for i in range(4)})
    return out


def _reference_outputs(x: np.ndarray, last_rpm, P: reference.Parameters) -> dict[str, float]:
    """The FMU's outputs at hybrid state x (what quadfmu.simulate hands a controller), U1..U4
    from the rpm of the step that ended here (at t_0, hover's)."""
    xi, eta, xi_dot, omega_B = reference.unpack_state(x)
    R = reference.rotation_matrix(*eta)
    U = (reference.controls(reference.omega_from_rpm(last_rpm), P) if last_rpm is not None
         else (P.m * P.g, 0.0, 0.0, 0.0))
    phi, theta, psi = eta
    values = (*xi, reference.wrap_angle(phi), theta, reference.wrap_angle(psi), *(R.T @ xi_dot),
              *xi_dot, *omega_B, *U, *reference.quaternion_from_rotation(R))
    names = ("X", "Y", "Z", "phi", "theta", "psi", "u", "v", "w", "Xdot", "Ydot", "Zdot",
             "p", "q", "r", "U1", "U2", "U3", "U4", "qw", "qx", "qy", "qz")
    return {name: float(v) for name, v in zip(names, values, strict=True)}
