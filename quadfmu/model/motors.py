"""Motors and battery from Python (input_mode 2): the inverse motor model, a throttle
adapter for the rotor-speed controllers (the hover endurance flown with them is
quadfmu.endurance).

The FMU integrates the motors and the pack (fmu_src/core/quad_physics.h, docs/motors-and-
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
    from quadfmu.model.motors import Throttled
    ctrl = Throttled(LQR("f450", setpoint=Setpoint(Z=1.0)), "f450")
    result = quadfmu.simulate(throttle=ctrl, parameter_set="f450", stop_time=5.0,
                              initial={"Z": 1.0})
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from quadfmu.errors import OptionError
from quadfmu.model import parameters as parameter_sets

# What the inverse model reads from a parameter set, with the table's defaults under it.
MOTOR_PARAMETERS = ("d", "Kv", "R_m", "i_0")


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


