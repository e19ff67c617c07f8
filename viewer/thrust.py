"""The rotors' thrusts the scene's arrows and the rerun recording's show: f_i = b·ω_i² from
the rotor speeds a sample carries."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from quadfmu.model.vehicle import RPM_PER_RAD_S

from .trajectory import RPM

# The rotor speeds the thrust arrows are drawn from: the rotors' own where the model has
# rotor lag (n_i_actual), else the commanded ones.
ACTUAL_RPM = ("n1_actual", "n2_actual", "n3_actual", "n4_actual")


def rotor_thrusts(rpm, b: float) -> np.ndarray:
    """f_i = b·ω_i², N, for rotor speeds n_i in rpm (the summands of eq. 16): the arrows'
    lengths. U1..U4 themselves are the FMU's outputs, never recomputed here."""
    omega = np.asarray(rpm, dtype=float) / RPM_PER_RAD_S
    return b * omega**2


def shown_rpm(sample: Mapping[str, float]) -> list[float] | None:
    """The rotor speeds a sample's arrows show (see ACTUAL_RPM), None where it has none."""
    for names in (ACTUAL_RPM, RPM):
        values = [sample.get(n) for n in names]
        if all(v is not None for v in values):
            return values
    return None
