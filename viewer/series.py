"""The groups of curves the viewer plots, one definition for the viser plots, the readouts'
units and the rerun recording's time-series views.

A group is one plot: its outputs share a unit (and, for U1 against U2..U4, an axis of
their own where the sizes differ by four orders). A group shows only where a run carries
its names, so a group for outputs a model does not have yet costs nothing: add a `Group`
to GROUPS and the plots, the rerun series and the blueprint's views follow.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def _same(values: np.ndarray) -> np.ndarray:
    return values


@dataclass(frozen=True)
class Group:
    """One plot: outputs by name, their labels, the unit shown, the conversion to it."""

    key: str  # entity path segment and GUI name: "attitude"
    title: str
    names: tuple[str, ...]
    labels: tuple[str, ...]
    unit: str
    to_unit: Callable[[np.ndarray], np.ndarray] = _same
    # Names plotted against a second axis on the right, with its own unit.
    right: tuple[str, ...] = ()
    right_unit: str = ""
    # Names a run must also carry for the group to show: the battery's outputs exist in
    # every run of the FMU but mean something only where throttles drive the motors.
    needs: tuple[str, ...] = ()
    # A colour (RGB) per name where the group's own (COMPONENT_COLOURS by place) do not fit:
    # a measurement and the truth it measures, axis by axis.
    colours: tuple[tuple[int, int, int], ...] = ()

    def present(self, names) -> bool:
        return (any(n in names for n in self.names)
                and all(n in names for n in self.needs))

    def unit_of(self, name: str) -> str:
        return self.right_unit if name in self.right else self.unit

    def colour(self, j: int) -> tuple[int, int, int]:
        """The colour of the group's j-th name in a single run."""
        return (self.colours or COMPONENT_COLOURS)[j]


THROTTLES = ("throttle1", "throttle2", "throttle3", "throttle4")
# The raw IMU against the truth it measures (the GNC system's runs: viewer.trajectory), X
# red, Y green, Z blue as the axes: the samples light, the truth dark over them.
IMU_ACCEL = ("sensors.imu_ax", "sensors.imu_ay", "sensors.imu_az")
IMU_GYRO = ("sensors.imu_gx", "sensors.imu_gy", "sensors.imu_gz")
MEASURED_AND_TRUE = ((245, 150, 150), (140, 210, 140), (150, 170, 245), (170, 0, 0),
                     (0, 110, 0), (0, 30, 170))

GROUPS: tuple[Group, ...] = (
    Group("attitude", "attitude φ θ ψ", ("phi", "theta", "psi"), ("φ", "θ", "ψ"), "°",
          np.degrees),
    Group("position", "position X Y Z", ("X", "Y", "Z"), ("X", "Y", "Z"), "m"),
    Group("rpm", "rotor speeds n1..n4", ("n1", "n2", "n3", "n4"), ("n1", "n2", "n3", "n4"),
          "rpm"),
    Group("controls", "controls U1..U4", ("U1", "U2", "U3", "U4"), ("U1", "U2", "U3", "U4"),
          "N", right=("U2", "U3", "U4"), right_unit="N·m"),
    # Motors and battery (input_mode 2, docs/motors-and-battery.md).
    Group("throttle", "throttles", THROTTLES, ("t1", "t2", "t3", "t4"), "1"),
    Group("currents", "motor currents i1..i4", ("i1", "i2", "i3", "i4"),
          ("i1", "i2", "i3", "i4"), "A", needs=THROTTLES[:1]),
    Group("battery", "battery V_batt, I_batt", ("V_batt", "I_batt"), ("V_batt", "I_batt"),
          "V", right=("I_batt",), right_unit="A", needs=THROTTLES[:1]),
    Group("charge", "state of charge, power", ("SoC", "P_batt"), ("SoC", "P_batt"), "1",
          right=("P_batt",), right_unit="W", needs=THROTTLES[:1]),
    # The GNC system's raw IMU (docs/sensors.md) against the plant's truth.
    Group("imu_accel", "accelerometer imu_a against ax_B ay_B az_B",
          (*IMU_ACCEL, "ax_B", "ay_B", "az_B"),
          ("imu_ax", "imu_ay", "imu_az", "ax_B", "ay_B", "az_B"), "m/s²",
          needs=IMU_ACCEL[:1], colours=MEASURED_AND_TRUE),
    Group("imu_gyro", "gyroscope imu_g against p q r", (*IMU_GYRO, "p", "q", "r"),
          ("imu_gx", "imu_gy", "imu_gz", "p", "q", "r"), "°/s", np.degrees,
          needs=IMU_GYRO[:1], colours=MEASURED_AND_TRUE),
)

# The setpoints a closed loop flies to, by the output they are a setpoint of; the live
# flight records them under these names beside the outputs.
SETPOINTS = {"X": "X_setpoint", "Y": "Y_setpoint", "Z": "Z_setpoint", "psi": "psi_setpoint"}

# Colours of a group's curves in a single run (RGB): the axes' red, green, blue, then grey.
COMPONENT_COLOURS = ((220, 40, 40), (30, 150, 40), (40, 80, 220), (120, 120, 120))

# Colours of compared runs (RGB), the first the single run's trail magenta; hues kept away
# from the rotors' orange and sky blue and the thrust arrows' green, so that a run's trail
# is told apart from the vehicle's parts.
RUN_COLOURS = ((200, 0, 160), (0, 140, 140), (120, 70, 220), (120, 120, 0), (215, 25, 35),
               (90, 90, 90))


def run_colour(k: int) -> tuple[int, int, int]:
    return RUN_COLOURS[k % len(RUN_COLOURS)]


def hex_colour(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(int(c) for c in rgb))


def unique_names(bases: list[str], suffix: Callable[[str, int], str]) -> list[str]:
    """The names in order, a repeat made unique as suffix(name, n) with n = 2, 3, ...: a
    second "case 2" in a comparison gets a legend entry and a stream of its own."""
    out: list[str] = []
    for base in bases:
        name, n = base, 1
        while name in out:
            n += 1
            name = suffix(base, n)
        out.append(name)
    return out
