"""How long a pack lasts: a hover flown through the FMU in input_mode 2 until the pack is
empty, the throttles the inverse motor model's (quadfmu.motors) for the hover speed."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadfmu.errors import OptionError
from quadfmu.fmu.simulation import check, simulate
from quadfmu.model import parameters as parameter_sets
from quadfmu.model.motors import InverseMotor, motor_values

# The usual rule for LiPo packs: land with a fifth of the charge left, which keeps the cells
# above about 3.7 V at rest and spares them.
USABLE_FRACTION = 0.8


@dataclass(frozen=True)
class Endurance:
    """A hover flown until the pack is empty (`endurance`)."""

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
