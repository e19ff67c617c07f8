"""The vehicle ArduPilot flies: the co-simulation FMU, one communication step per frame.

A quadfmu.stepper.Stepper checks the options, loads and initialises the FMU and resets it;
each frame then goes through the fmi2SetReal, fmi2DoStep and fmi2GetReal the loaded binary
exports (quadfmu.fmu.instance._raw_functions, the calls simulate's own loop makes), called
from C (fmu_src/batch/quad_sitl.c): no Python between them, no argument conversion. The
results are the FMU's, bit for bit (docs/sitl.md, "Speed: where the time goes").

Time is t_base + k*h: h is 1 / frame_rate of the servo packets, and a new frame rate starts
a new base at the time reached.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from quadfmu.errors import FMUError, OptionError
from quadfmu.fmu.instance import _is_fmi3, _raw_functions
from quadfmu.fmu.stepper import Stepper
from quadfmu.sitl import native

# What the bridge sets unless told otherwise (--param overrides each), and why:
SITL_DEFAULTS = {
    # ArduPilot starts on the ground, disarmed, rotors stopped: the ground carries the
    # vehicle until the thrust lifts it (the FMU's ground contact).
    "ground": 1,
    # Rotor drag (blade flapping and induced drag) of a 1 kg quadcopter on 10-inch
    # propellers, guessed at 0.25 N per m/s of air speed; without a drag the wind of
    # --wind would not act at all (the FMU's wind acts only through the drag).
    "drag_lin": 0.25,
}

# What the reply is made of, read first every frame: the state and the plant's specific
# force (its outputs ax_B ay_B az_B, from the derivative the state is integrated with).
STATE = ("X", "Y", "Z", "Xdot", "Ydot", "Zdot", "u", "v", "w", "p", "q", "r",
         "qw", "qx", "qy", "qz", "n1_actual", "n2_actual", "n3_actual", "n4_actual",
         "ax_B", "ay_B", "az_B")
WIND_NAMES = ("wind_x_E", "wind_y_E", "wind_z_E")


class Plant:
    """The FMU stepped by `step(commands, h)`; `values` (and `value_array`) hold what was
    read at the time reached, in `read_names` order; `input_array` the inputs held."""

    def __init__(self, *, parameter_set: str | Path | None = "f450",
                 parameters: Mapping[str, float] | None = None,
                 max_rpm: float | None = None, wind_E=(0.0, 0.0, 0.0),
                 fmu: str | Path | None = None, step: float = 1.0 / 1200) -> None:
        chosen = {**SITL_DEFAULTS, **dict(parameters or {})}
        self.max_rpm = None if max_rpm is None else _positive("max_rpm", max_rpm, "rpm")
        if self.max_rpm is None:
            # Throttles drive the motors and battery (input_mode 2).
            self.stepper = Stepper(step=step, throttle=(0.0,) * 4,
                                   parameter_set=parameter_set, parameters=chosen, fmu=fmu)
        else:
            self.stepper = Stepper(step=step, rpm=(0.0,) * 4, parameter_set=parameter_set,
                                   parameters=chosen, fmu=fmu)
        self.wind_E = tuple(_finite(f"wind {n}", w) for n, w in zip("XYZ", wind_E, strict=True))
        self.input_names = self.stepper.input_names
        self.output_names = self.stepper.output_names
        used = self.stepper.parameters
        self.parameters = used
        self.g = float(used["g"])
        self.formulation = int(used["formulation"])
        self.ground = bool(used["ground"])
        model = self.stepper.model
        vr = model.value_references
        # The state first, in STATE's order (quad_sitl.c reads it by position), then the
        # other outputs.
        read = (*STATE, *(n for n in self.output_names if n not in STATE))
        self.read_names = read
        self._refs = np.array([vr[n] for n in read], dtype=np.uint32)
        self.value_array = np.zeros(len(read))
        self._input_refs = np.array([vr[n] for n in self.input_names], dtype=np.uint32)
        self._wind_refs = np.array([vr[n] for n in WIND_NAMES], dtype=np.uint32)
        self.input_array = np.zeros(4)
        # The time reached, the base of t = base + k h, k and h; C keeps them (quad_sitl.c).
        self.clock = np.zeros(4)
        instance = self.stepper._instance
        # SetReal for the wind at each reset (quad_sitl.c sets the inputs each step)
        *_, self._set = _raw_functions(instance.fmu, _is_fmi3(instance))
        self._component = instance.fmu.component
        self.lib = native.library()
        self.frame = self.lib.quad_sitl_new(
            self._component, int(_is_fmi3(instance)),
            *(_address(f) for f in _fmu_functions(instance)),
            self._input_refs.ctypes.data, self._refs.ctypes.data, len(self._refs),
            self.value_array.ctypes.data, self.input_array.ctypes.data, self.clock.ctypes.data)
        if not self.frame:
            raise MemoryError("quad_sitl_new")
        self.reset()

    @property
    def time(self) -> float:
        """The time reached, s."""
        return float(self.clock[0])

    @property
    def values(self) -> list[float]:
        """What was read at the time reached, in read_names order."""
        return self.value_array.tolist()

    def reset(self) -> None:
        """The vehicle back at its start, at t = 0, with the wind set."""
        self.stepper.reset()
        wind = np.array(self.wind_E, dtype=float)
        if self._set(self._component, self._wind_refs.ctypes.data, 3, wind.ctypes.data) > 1:
            self._fail("SetReal")
        self.clock[:] = 0.0  # h = 0: the first step starts a base at t = 0
        self.input_array[:] = 0.0
        self.check(self.lib.quad_sitl_read(self.frame))

    def step(self, commands, h: float) -> None:
        """Holds the four inputs (throttles or rpm) for h seconds from the time reached."""
        self.input_array[:] = commands
        self.check(self.lib.quad_sitl_step(self.frame, h))

    def check(self, code: int) -> None:
        """Raises FMUError for a failure code of quad_sitl.c (0 and replies pass)."""
        if code in native.FAILED_CALL:
            self._fail(native.FAILED_CALL[code])
        if code == native.NOT_FINITE:
            name, value = next((n, v) for n, v in zip(self.read_names, self.values,
                                                      strict=True) if not math.isfinite(v))
            raise FMUError("fmi2GetReal", [f"{name} is {value} at t = {self.time:g} s"])
        if code == native.NO_MEMORY:
            raise MemoryError("the SITL recording")

    def _fail(self, name: str) -> None:
        raise FMUError(f"fmi2{name}", self.stepper._instance.messages)

    def state(self) -> dict[str, float]:
        """Everything read at the time reached, in the model's frames (E, B), by name."""
        return dict(zip(self.read_names, self.values, strict=True))

    def specific_force_B(self) -> tuple[float, float, float]:
        """The accelerometer's reading in B: the plant's ax_B ay_B az_B, which read +g along
        Z_B resting on the ground (the contact carries the weight)."""
        return tuple(self.values[len(STATE) - 3:len(STATE)])

    def close(self) -> None:
        if self.frame:
            self.lib.quad_sitl_free(self.frame)
            self.frame = None
        self.stepper.close()


def _fmu_functions(instance):
    """SetReal, DoStep and GetReal of the loaded binary (FMI 3.0: SetFloat64, DoStep,
    GetFloat64), in quad_sitl_new's order."""
    names = ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64") if _is_fmi3(instance) else \
        ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
    return [instance.fmu.dll[n] for n in names]


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


def _finite(name: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{name} must be a number, not {value!r}") from None
    if not math.isfinite(number):
        raise OptionError(f"{name} must be finite, not {value!r}")
    return number


def _positive(name: str, value, unit: str) -> float:
    number = _finite(name, value)
    if number <= 0:
        raise OptionError(f"{name} must be > 0 {unit}, not {value!r}")
    return number
