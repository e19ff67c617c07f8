"""The vehicle as the controllers and the linearisation see it: one home each for the
mixer (U = M·ω², eqs. 16, 18-20, in the paper's '+' layout and the FMU's 'X'), the hover
speed, the measured state's names, the FMU's formulations and `vehicle()`, which turns any
way of naming a vehicle into quadfmu.reference.Parameters.

quadfmu.reference keeps its own movement matrix (eq. 22): it is the independent oracle these
are tested against.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from quadfmu.errors import OptionError
from quadfmu.model import parameters as parameter_sets
from quadfmu.model.parameters import hover_omega as hover_omega

# The measured state, read from the FMU's outputs in this order: the hybrid state of
# eq. (27) (quadfmu.reference.STATE_NAMES gives all three formulations' layouts).
STATE_NAMES = ("X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r")

# The formulations the FMU integrates, by its `formulation` parameter: the body frame of
# eq. (24) and the hybrid frame of eq. (27) (the reference model adds a third of its own).
FORMULATIONS = {"body": 1, "hybrid": 2}

RPM_PER_RAD_S = 30.0 / math.pi


PARAMETER_UNITS = {
    "m": "kg",
    "g": "m/s2",
    "l": "m",
    "Ixx": "kg.m2",
    "Iyy": "kg.m2",
    "Izz": "kg.m2",
    "b": "N.s2",
    "d": "N.m.s2",
    "Jtp": "kg.m2",
}


# gyro_form: 1 = the gyroscopic torque of the rotors spinning as ROTOR_SPIN says (the
# default), 2 = eq. (14) as printed, which is that of the opposite spins.
GYRO_FORMS = (1, 2)


@dataclass(frozen=True)
class Parameters:
    """Vehicle parameters in SI units (eqs. 9, 16-21, 14); see PARAMETER_UNITS."""

    m: float
    g: float
    l: float  # noqa: E741  (the paper's symbol for the arm length)
    Ixx: float
    Iyy: float
    Izz: float
    b: float
    d: float
    Jtp: float
    gyro_form: int = 1

    def __post_init__(self):
        if self.gyro_form not in GYRO_FORMS or isinstance(self.gyro_form, bool):
            raise ValueError(f"parameter gyro_form must be 1 or 2, got {self.gyro_form!r}")
        object.__setattr__(self, "gyro_form", int(self.gyro_form))
        for name in PARAMETER_UNITS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"parameter {name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"parameter {name} must be finite, got {value!r}")
            # Zero switches a term off (Jtp: no gyroscopic torque; b, d, g: no
            # thrust, drag torque or gravity, as the FMU allows); m, l and the
            # moments of inertia divide or set a lever and must be positive.
            if value < 0 or (value == 0 and name not in ("Jtp", "b", "d", "g")):
                raise ValueError(f"parameter {name} must be positive, got {value!r}")
            object.__setattr__(self, name, float(value))

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> Parameters:
        """Build from a mapping with exactly the keys of PARAMETER_UNITS, and optionally
        gyro_form (default 1)."""
        missing = sorted(set(PARAMETER_UNITS) - set(values))
        unknown = sorted(set(values) - set(PARAMETER_UNITS) - {"gyro_form"})
        if missing or unknown:
            raise ValueError(f"parameters: missing {missing}, unknown {unknown}")
        form = {"gyro_form": values["gyro_form"]} if "gyro_form" in values else {}
        return cls(**{name: values[name] for name in PARAMETER_UNITS}, **form)

    @classmethod
    def from_toml(cls, path: str | Path) -> Parameters:
        """Read a parameter-set file (quadfmu/parameter_sets/*.toml).

        Each entry of its [parameters] table is an inline table with at least
        `value` and `unit`; the unit must be the one in PARAMETER_UNITS.
        """
        import tomllib

        with open(path, "rb") as stream:
            table = tomllib.load(stream)["parameters"]
        values = {}
        for name, entry in table.items():
            expected = PARAMETER_UNITS.get(name)
            if expected is not None and entry["unit"] != expected:
                raise ValueError(
                    f"{path}: {name} has unit {entry['unit']!r}, expected {expected!r}"
                )
            values[name] = entry["value"]
        return cls.from_dict(values)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _as_parameters(params: Parameters | Mapping[str, float]) -> Parameters:
    if isinstance(params, Parameters):
        return params
    return Parameters.from_dict(params)


def vehicle(params) -> Parameters:
    """quadfmu.reference.Parameters from a set name ("paper"), a TOML path, a
    ParameterSet, a mapping of the nine vehicle parameters, or Parameters itself."""
    if isinstance(params, Parameters):
        return params
    if isinstance(params, str | Path | parameter_sets.ParameterSet):
        # The paper's model of the vehicle: a set's motor, battery and other extension
        # values are not in it (gyro_form is, when a set gives it).
        values = parameter_sets.load(params).values()
        return Parameters.from_dict(
            {k: v for k, v in values.items()
             if k in PARAMETER_UNITS or k == "gyro_form"})
    if isinstance(params, Mapping):
        return Parameters.from_dict(params)
    raise OptionError(
        f"params must be a parameter-set name or path, a ParameterSet, a mapping or "
        f"quadfmu.reference.Parameters, not {type(params).__name__}"
    )


# ---- the mixer ---------------------------------------------------------------------------


# Rotor layouts the mixer knows, by the FMU's `configuration` (1 '+', 2 'X'): the paper's
# '+' frame with rotors on the body axes, and the 'X' frame with them at 45° between the
# axes (fmu_src/core/quad_physics.h phys_mix).
LAYOUTS = {"+": 1, "X": 2}
# The X frame's lever arm of each rotor about the body axes, as a fraction of l: 1/√2
# (fmu_src/core/quad_physics.h writes the same constant).
X_ARM = 0.70710678118654752440


def layout_of(configuration) -> str:
    """The layout ('+' or 'X') of an FMU `configuration` value (1 or 2)."""
    for name, value in LAYOUTS.items():
        if configuration == value:
            return name
    raise OptionError(f"configuration must be 1 ('+') or 2 ('X'), not {configuration!r}")


def _check_layout(layout: str) -> str:
    if layout not in LAYOUTS:
        raise OptionError(f"layout must be '+' or 'X', not {layout!r}")
    return layout


def mixer_matrix(P: Parameters) -> np.ndarray:
    """M of U = M·ω² for the '+' layout, the rows of eqs. (16), (18)-(20) (the last four rows
    of eq. 22's E_B)."""
    b, bl, d = P.b, P.b * P.l, P.d
    return np.array(
        [
            [b, b, b, b],
            [0.0, -bl, 0.0, bl],
            [-bl, 0.0, bl, 0.0],
            [-d, d, -d, d],
        ]
    )


def omega_squared_from_controls(U, params="paper", *, layout: str = "+") -> np.ndarray:
    """The squared rotor speeds ω1²..ω4² (rad²/s²) of `rpm_from_controls`, before the clip.

    Layout '+' solves eqs. (16), (18)-(20). Layout 'X' solves the FMU's X-frame mixer,
    U2 = a·(ω1² + ω4² − ω2² − ω3²), U3 = a·(ω3² + ω4² − ω1² − ω2²) with a = b·l/√2 (U1 and
    U4 as in '+'); its four rows are orthogonal, so the inverse is their transpose::

        ω1² = U1/(4b) + U2/(4a) − U3/(4a) − U4/(4d)
        ω2² = U1/(4b) − U2/(4a) − U3/(4a) + U4/(4d)
        ω3² = U1/(4b) − U2/(4a) + U3/(4a) − U4/(4d)
        ω4² = U1/(4b) + U2/(4a) + U3/(4a) + U4/(4d)
    """
    P = vehicle(params)
    U = np.asarray(U, dtype=float)
    b, bl, d = P.b, P.b * P.l, P.d
    U1, U2, U3, U4 = U[..., 0], U[..., 1], U[..., 2], U[..., 3]
    if _check_layout(layout) == "X":
        a4 = 4.0 * bl * X_ARM
        return np.stack(
            [
                U1 / (4 * b) + U2 / a4 - U3 / a4 - U4 / (4 * d),
                U1 / (4 * b) - U2 / a4 - U3 / a4 + U4 / (4 * d),
                U1 / (4 * b) - U2 / a4 + U3 / a4 - U4 / (4 * d),
                U1 / (4 * b) + U2 / a4 + U3 / a4 + U4 / (4 * d),
            ],
            axis=-1,
        )
    return np.stack(
        [
            U1 / (4 * b) - U3 / (2 * bl) - U4 / (4 * d),
            U1 / (4 * b) - U2 / (2 * bl) + U4 / (4 * d),
            U1 / (4 * b) + U3 / (2 * bl) - U4 / (4 * d),
            U1 / (4 * b) + U2 / (2 * bl) + U4 / (4 * d),
        ],
        axis=-1,
    )


def controls_from_omega_squared(omega_sq, params="paper", *, layout: str = "+") -> np.ndarray:
    """U1..U4 of squared rotor speeds ω1²..ω4² (rad²/s²): the FMU's mixer (phys_mix in
    fmu_src/core/quad_physics.h) for layout '+' (eqs. 16, 18-20) or 'X', the forward map that
    `omega_squared_from_controls` inverts."""
    P = vehicle(params)
    w2 = np.asarray(omega_sq, dtype=float)
    w1, w2_, w3, w4 = w2[..., 0], w2[..., 1], w2[..., 2], w2[..., 3]
    U1 = P.b * (w1 + w2_ + w3 + w4)
    U4 = P.d * (-w1 + w2_ - w3 + w4)
    if _check_layout(layout) == "X":
        arm = P.b * P.l * X_ARM
        U2 = arm * ((w1 + w4) - (w2_ + w3))
        U3 = arm * ((w3 + w4) - (w1 + w2_))
    else:
        U2 = P.b * P.l * (w4 - w2_)
        U3 = P.b * P.l * (w3 - w1)
    return np.stack([U1, U2, U3, U4], axis=-1)
