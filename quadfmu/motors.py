"""Motors and battery from Python (input_mode 2): the inverse motor model, a throttle
adapter for the rotor-speed controllers, and the hover endurance of a parameter set.

The FMU integrates the motors and the pack (fmu_src/quad_physics.h, docs/motors-and-
battery.md); this module only inverts the motor's steady state to command it. A DC motor
with its inductance neglected, at rotor speed ω and voltage V_k = throttle·V_batt, draws
i = (V_k − ω/K_v)/R_m and turns its propeller against the drag torque d·ω² of eq. (20)
with the shaft torque (i − i_0)/K_v. In steady state, then::

    i   = i_0 + K_v·d·ω²                  (the current that carries the propeller)
    V_k = R_m·i + ω/K_v                   (winding drop plus back-EMF)
    throttle = V_k / V_batt

with K_v in rad/s per volt (the datasheet's rpm/V times π/30).

    import quadfmu
    from quadfmu.control import LQR, Setpoint
    from quadfmu.motors import Throttled
    ctrl = Throttled(LQR("f450", setpoint=Setpoint(Z=1.0)), "f450")
    result = quadfmu.simulate(throttle=ctrl, parameter_set="f450", stop_time=5.0,
                              initial={"Z": 1.0})
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from quadfmu import parameters as parameter_sets
from quadfmu.errors import OptionError

# What the inverse model reads from a parameter set, with the table's defaults under it.
MOTOR_PARAMETERS = ("d", "Kv", "R_m", "i_0")

# The usual rule for LiPo packs: land with a fifth of the charge left, which keeps the cells
# above about 3.7 V at rest and spares them.
USABLE_FRACTION = 0.8


def motor_values(params) -> dict[str, float]:
    """Every parameter of a set (name, path, ParameterSet or mapping over the paper set),
    with the table's defaults for the motor and battery values the set leaves out."""
    rows = parameter_sets.fmu_parameters()
    values = {name: float(row["start"]) for name, row in rows.items() if "start" in row}
    if isinstance(params, Mapping):
        values.update(parameter_sets.load("paper").values())
        values.update({k: float(v) for k, v in params.items()})
    else:
        values.update(parameter_sets.load(params).values())
    return values


@dataclass(frozen=True)
class InverseMotor:
    """The steady-state inverse of the motor model (module docstring) for one vehicle."""

    d: float  # N.m.s2, eq. (20)
    kv: float  # rad/s per V
    R_m: float  # ohm
    i_0: float  # A

    @classmethod
    def of(cls, params="paper") -> InverseMotor:
        P = motor_values(params)
        return cls(d=P["d"], kv=P["Kv"] * math.pi / 30.0, R_m=P["R_m"], i_0=P["i_0"])

    def throttle(self, n_rpm, V_batt: float) -> np.ndarray:
        """The throttles at which the motors at pack voltage V_batt (V) hold the rotor
        speeds n_rpm in steady state, clipped to [0, 1]."""
        if not (math.isfinite(V_batt) and V_batt > 0.0):
            raise OptionError(f"V_batt = {V_batt!r} V: a throttle needs a positive pack "
                              "voltage")
        w = np.asarray(n_rpm, dtype=float) * (math.pi / 30.0)
        current = self.i_0 + self.kv * self.d * w * w
        return np.clip((self.R_m * current + w / self.kv) / V_batt, 0.0, 1.0)


def throttle_for_speed(n_rpm, V_batt: float, params="paper") -> np.ndarray:
    """The throttles at which motors at pack voltage V_batt (V) hold the rotor speeds n_rpm
    in steady state (module docstring), clipped to [0, 1]."""
    return InverseMotor.of(params).throttle(n_rpm, V_batt)


class Throttled:
    """A rotor-speed controller ``ctrl(t, outputs) -> (n1..n4)`` flown in input_mode 2: its
    speeds become throttles through the inverse motor model at the measured V_batt.

    The steady-state inverse leaves out the rotor's inertia, so a commanded speed is reached
    with the motor's own time constant (about 30 ms for the f450's 10-inch propeller),
    not at once as in input_mode 1."""

    def __init__(self, controller: Callable, params="paper"):
        self.controller = controller
        self.motor = InverseMotor.of(params)

    def reset(self) -> None:
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, t: float, outputs: Mapping[str, float]) -> tuple[float, ...]:
        if "V_batt" not in outputs:
            raise OptionError("Throttled needs the output V_batt: fly the FMU in input_mode 2")
        rpm = self.controller(t, outputs)
        return tuple(float(v) for v in self.motor.throttle(rpm, outputs["V_batt"]))


@dataclass(frozen=True)
class Endurance:
    """A hover flown until the pack is empty (quadfmu.motors.endurance)."""

    parameter_set: str
    hover_rpm: float  # rpm, where 4·b·ω² = m·g (eq. 16)
    throttle_start: float  # the hover throttle on a full pack
    current_start: float  # A, I_batt at the start of the hover
    power_start: float  # W, P_batt at the start
    usable_time: float  # s, until USABLE_FRACTION of the charge is drawn (SoC 0.2)
    empty_time: float  # s, until SoC = 0 (the ESCs cut off)
    energy: float  # Wh, drawn from the pack until empty (V_batt·I_batt integrated)

    def summary(self) -> str:
        return "\n".join([
            f"hover endurance of {self.parameter_set} (input_mode 2, open-loop hover "
            "throttle from the inverse motor model)",
            f"  hover speed        {self.hover_rpm:8.0f} rpm",
            f"  throttle, full     {self.throttle_start:8.3f}",
            f"  pack current       {self.current_start:8.2f} A at the start",
            f"  electrical power   {self.power_start:8.1f} W at the start",
            f"  to 80 % drawn      {self.usable_time / 60:8.2f} min (the usual landing point)",
            f"  to empty           {self.empty_time / 60:8.2f} min",
            f"  energy delivered   {self.energy:8.2f} Wh",
        ])


def endurance(param_set="f450", *, parameters: Mapping[str, float] | None = None,
              step: float = 0.1, fmu=None) -> Endurance:
    """Hovers the vehicle of `param_set` in input_mode 2 until its pack is empty: every
    communication step the four throttles are the inverse motor model's for the hover speed
    at the measured V_batt (a feed-forward hover; the sag of the pack is followed, altitude
    is not held). `parameters` override values of the set by name (m=1.2, capacity=3000),
    as in quadfmu.simulate. Returns the times to 80 % drawn and to empty."""
    from quadfmu.simulation import check, simulate

    chosen = parameter_sets.load(param_set)
    overrides = dict(parameters or {})
    # Names and values checked as simulate checks them, before the hover is worked out.
    check(throttle=(0.0,) * 4, parameter_set=chosen, parameters=overrides or None)
    values = {**motor_values(chosen), **{k: float(v) for k, v in overrides.items()}}
    n_hover = parameter_sets.hover_rpm(values)
    motor = InverseMotor.of(values)

    def hover(t, outputs):
        return tuple(float(v) for v in motor.throttle([n_hover] * 4, outputs["V_batt"]))

    # The time to empty at the starting current, from a short first flight; the long one
    # runs a quarter longer, the pack sagging and the current rising as it empties.
    names = ["V_batt", "I_batt", "SoC", "P_batt"]
    options = dict(parameter_set=chosen, parameters=overrides or None, step=step,
                   outputs=names, fmu=fmu, initial={"Z": 100.0})
    first = simulate(throttle=hover, stop_time=10 * step, **options)
    current = float(first["I_batt"][-1])
    if not current > 0.0:
        raise OptionError(f"{chosen.name}: the hover draws no current; is it motorised?")
    guess = 3.6 * values["capacity"] * values["SoC_start"] / current
    stop = step * math.ceil(1.25 * guess / step)
    run = simulate(throttle=hover, stop_time=stop, **options)
    soc, t = run["SoC"], run.time
    power = run["P_batt"]
    empty = np.flatnonzero(soc <= 0.0)
    if empty.size == 0:
        raise OptionError(f"{chosen.name}: the pack was not empty after {stop:g} s")
    usable = np.flatnonzero(soc <= 1.0 - USABLE_FRACTION)
    k = int(empty[0])
    energy = float(np.trapezoid(power[: k + 1], t[: k + 1])) / 3600.0
    name = chosen.name
    if overrides:
        name += " with " + ", ".join(f"{k}={v:g}" for k, v in overrides.items())
    return Endurance(
        parameter_set=name, hover_rpm=n_hover,
        throttle_start=float(first["throttle1"][-1]), current_start=current,
        power_start=float(first["P_batt"][-1]), usable_time=float(t[int(usable[0])]),
        empty_time=float(t[k]), energy=energy,
    )
