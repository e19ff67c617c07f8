"""Vehicle parameter sets, the hover rotor speed, and b and d from propeller data.

A parameter set is plain data in ``quadfmu/parameter_sets/NAME.toml``::

    name = "os4"                      # the file's stem
    title = "..."                     # one line
    source = "..."                    # the citation the values come from
    [parameters]                      # every vehicle parameter of the FMU, each with
    m = { value = 0.53, unit = "kg", origin = "measured", note = "..." }
    [derived]                         # optional: values computed from the above, for the reader
    hover_rpm = { value = 1946.2, unit = "rpm", origin = "derived", note = "..." }

``origin`` says where a value comes from: measured (by the cited authors), derived (computed
from other values, the note says how), calibrated (fitted to published results), chosen (a
round value picked for a reason) or guessed (an estimate, the note gives the reasoning).
Units are the FMU's own (fmu_src/Quadcopter/model.toml) and are checked, so a set cannot
silently mean grams where the FMU expects kilograms. The simulation settings ``internal_step`` and
``formulation`` are not vehicle data and do not belong in a set.

Propeller coefficients, eqs. (17) and (21) of the paper, with A = π·r² the disk area::

    b = C_T·ρ·A·r²      thrust      T = b·ω²
    d = C_P·ρ·A·r³      drag torque Q = d·ω²

Here C_T and C_P are the rotor (helicopter) coefficients, referred to the tip speed ω·r.
Propeller tables (UIUC, APC) use T = C_T'·ρ·n²·D⁴ and P = C_P'·ρ·n³·D⁵ with n in rev/s and
D = 2r; `rotor_coefficients` converts: C_T = 4·C_T'/π³, C_P = 4·C_P'/π⁴.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

from quadfmu.checks import finite_number, positive_number
from quadfmu.errors import ParameterSetError, ParameterValueError, UnknownNameError

PARAMETER_SET_DIR = Path(__file__).resolve().parents[1] / "parameter_sets"  # quadfmu/parameter_sets


ORIGINS = ("measured", "derived", "calibrated", "chosen", "guessed")

# Sea-level density of the ICAO standard atmosphere (15 °C, 101325 Pa), kg/m³.
RHO_SEA_LEVEL = 1.225

_TOP_LEVEL_KEYS = {"name", "title", "source", "parameters", "derived"}
_ENTRY_KEYS = {"value", "unit", "origin", "note"}


@dataclass(frozen=True)
class Parameter:
    """One value of a parameter set with its unit, where it comes from, and why."""

    name: str
    value: float
    unit: str
    origin: str
    note: str = ""


@dataclass(frozen=True)
class ParameterSet:
    """A named, cited set of vehicle parameters (see the module docstring)."""

    name: str
    title: str
    source: str
    parameters: Mapping[str, Parameter]
    derived: Mapping[str, Parameter]
    path: Path | None = None

    def values(self) -> dict[str, float]:
        """name -> value, in the FMU's units."""
        return {name: p.value for name, p in self.parameters.items()}

    @property
    def hover_rpm(self) -> float:
        """Rotor speed at which 4·b·ω² = m·g (eq. 16), rpm."""
        return hover_rpm(self.values())


def vehicle_parameters() -> dict[str, dict]:
    """The paper's vehicle parameters, which every set gives (name -> its row of
    fmu_src/Quadcopter/model.toml), in table order."""
    return {name: row for name, row in _fmu_parameters().items()
            if not row.get("setting") and not row.get("extension")}


def extension_parameters() -> dict[str, dict]:
    """Parameters beyond the paper (rotor lag, drag, ground, X frame, motors and battery,
    the gyroscopic sign): a set may give them; their defaults switch them off (gyro_form's
    default 1 is the consistent sign, not eq. 14 as printed: docs/conventions.md)."""
    return {name: row for name, row in _fmu_parameters().items() if row.get("extension")}


@lru_cache(maxsize=1)
def _fmu_parameters() -> dict[str, dict]:
    from quadfmu.fmu import variable_table

    return {v["name"]: v for v in variable_table()["variable"] if v["causality"] == "parameter"}


def fmu_parameters() -> dict[str, dict]:
    """Every FMU parameter, settings included (name -> row of fmu_src/Quadcopter/model.toml)."""
    return dict(_fmu_parameters())


def available() -> list[str]:
    """Names of the parameter sets shipped in quadfmu/parameter_sets/."""
    return sorted(p.stem for p in PARAMETER_SET_DIR.glob("*.toml"))


def load(name_or_path: str | Path) -> ParameterSet:
    """A parameter set by name ("paper", "os4", ...) or by the path of a TOML file."""
    if isinstance(name_or_path, ParameterSet):
        return name_or_path
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text or "\\" in text:
        path = Path(text)
        if not path.is_file():
            raise ParameterSetError(f"parameter set file not found: {path}")
    else:
        path = PARAMETER_SET_DIR / f"{text}.toml"
        if not path.is_file():
            raise UnknownNameError("parameter set", text, available())
    return _load_file(path)


# path -> ((mtime_ns, size), its set): a set is read again only once its file changes. Each
# caller gets its own mappings, so none can change what the next one gets.
_LOADED: dict[Path, tuple[tuple[int, int], ParameterSet]] = {}


def _load_file(path: Path) -> ParameterSet:
    try:
        stat = path.stat()
    except OSError as exc:
        raise ParameterSetError(f"cannot read {path}: {exc.strerror}") from None
    stamp = (stat.st_mtime_ns, stat.st_size)
    cached = _LOADED.get(path)
    if cached is None or cached[0] != stamp:
        cached = _LOADED[path] = (stamp, _read_file(path))
    return replace(cached[1], parameters=dict(cached[1].parameters),
                   derived=dict(cached[1].derived))


def _read_file(path: Path) -> ParameterSet:
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterSetError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ParameterSetError(f"cannot read {path}: {exc.strerror}") from None
    unknown = sorted(set(data) - _TOP_LEVEL_KEYS)
    if unknown:
        raise ParameterSetError(
            f"{path}: unknown key {unknown[0]!r}; a set has {', '.join(sorted(_TOP_LEVEL_KEYS))}"
        )
    for key in ("name", "title", "source"):
        if not isinstance(data.get(key), str) or not data[key].strip():
            raise ParameterSetError(f"{path}: {key!r} must be a non-empty string")
    if data["name"] != path.stem:
        raise ParameterSetError(f"{path}: name = {data['name']!r} differs from the file name")
    table = data.get("parameters")
    if not isinstance(table, dict):
        raise ParameterSetError(f"{path}: no [parameters] table")

    expected = vehicle_parameters()
    optional = extension_parameters()
    for name in table:
        if name not in expected and name not in optional:
            if name in _fmu_parameters() and _fmu_parameters()[name].get("setting"):
                raise ParameterSetError(
                    f"{path}: {name!r} is a simulation setting, not a vehicle parameter; "
                    "pass it to simulate() instead"
                )
            raise ParameterSetError(f"{path}: {UnknownNameError('parameter', name, expected)}")
    missing = [name for name in expected if name not in table]
    if missing:
        raise ParameterSetError(f"{path}: missing parameter(s) {', '.join(missing)}")

    parameters = {}
    for name, row in {**expected, **{k: v for k, v in optional.items() if k in table}}.items():
        entry = _entry(path, "parameters", name, table[name])
        expected_unit = row.get("unit", "")  # a count (cells) or a switch has none: ""
        if entry.unit != expected_unit:
            raise ParameterSetError(
                f"{path}: {name} has unit {entry.unit!r}; the FMU expects {expected_unit!r}"
            )
        try:
            check_parameter_value(name, entry.value)
        except ParameterValueError as exc:
            raise ParameterSetError(f"{path}: {exc}") from None
        parameters[name] = entry

    derived = {}
    for name, raw in (data.get("derived") or {}).items():
        derived[name] = _entry(path, "derived", name, raw)
    return ParameterSet(
        name=data["name"], title=data["title"], source=data["source"],
        parameters=parameters, derived=derived, path=path,
    )


def _entry(path: Path, table: str, name: str, raw) -> Parameter:
    where = f"{path}: [{table}] {name}"
    if not isinstance(raw, dict):
        raise ParameterSetError(f"{where} must be an inline table {{value, unit, origin}}")
    unknown = sorted(set(raw) - _ENTRY_KEYS)
    if unknown:
        raise ParameterSetError(f"{where}: unknown key {unknown[0]!r}")
    for key in ("value", "unit", "origin"):
        if key not in raw:
            raise ParameterSetError(f"{where}: no {key!r}")
    value = raw["value"]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterSetError(f"{where}: value {value!r} is not a number")
    if raw["origin"] not in ORIGINS:
        raise ParameterSetError(
            f"{where}: origin {raw['origin']!r} is not one of {', '.join(ORIGINS)}"
        )
    note = raw.get("note", "")
    if not isinstance(note, str):
        raise ParameterSetError(f"{where}: note must be a string")
    return Parameter(name, float(value), str(raw["unit"]), raw["origin"], note)


def check_parameter_value(name: str, value) -> float:
    """`value` as a float if it is a valid value of FMU parameter `name` (finite, inside the
    range fmu_src/Quadcopter/model.toml declares); ParameterValueError or UnknownNameError
    otherwise."""
    rows = fmu_parameters()
    if name not in rows:
        raise UnknownNameError("parameter", name, rows)
    row = rows[name]
    number = finite_number(f"parameter {name}", value, error=ParameterValueError)
    if row["type"] == "Integer" and number != int(number):
        raise ParameterValueError(f"parameter {name} = {value!r} must be an integer")
    unit = f" {row['unit']}" if row.get("unit") else ""
    low, high = row.get("min"), row.get("max")
    if low is not None:
        if row.get("min_exclusive") and number <= low:
            raise ParameterValueError(f"parameter {name} = {number:g}{unit} must be > {low:g}")
        if number < low:
            raise ParameterValueError(f"parameter {name} = {number:g}{unit} must be >= {low:g}")
    if high is not None and number > high:
        raise ParameterValueError(f"parameter {name} = {number:g}{unit} must be <= {high:g}")
    return number


def hover_omega(vehicle) -> float:
    """ω0 with m·g = 4·b·ω0² (eq. 16), rad/s: the speed at which four equal rotors carry
    the weight, of a mapping of the parameters or of quadfmu.reference.Parameters."""
    if isinstance(vehicle, Mapping):
        m, g, b = vehicle["m"], vehicle["g"], vehicle["b"]
    else:
        m, g, b = vehicle.m, vehicle.g, vehicle.b
    return math.sqrt(m * g / (4.0 * b))


def hover_rpm(parameters: Mapping[str, float]) -> float:
    """The rotor speed n at which four equal rotors carry the weight (`hover_omega`) with
    ω = n·π/30, in rpm."""
    b = parameters["b"]
    if b <= 0:
        raise ParameterValueError(f"no hover rotor speed: thrust factor b = {b:g} N.s2")
    return hover_omega(parameters) * 30.0 / math.pi


def thrust_factor(C_T: float, rho: float, radius: float) -> float:
    """b = C_T·ρ·A·r² with A = π·r², eq. (17), in N·s² (rotor coefficient C_T, ρ in kg/m³,
    the propeller radius r in m)."""
    _positive("C_T", C_T, allow_zero=True)
    _positive("rho", rho)
    _positive("radius", radius)
    return C_T * rho * math.pi * radius**2 * radius**2


def drag_factor(C_P: float, rho: float, radius: float) -> float:
    """d = C_P·ρ·A·r³ with A = π·r², eq. (21), in N·m·s² (rotor power coefficient C_P)."""
    _positive("C_P", C_P, allow_zero=True)
    _positive("rho", rho)
    _positive("radius", radius)
    return C_P * rho * math.pi * radius**2 * radius**3


def rotor_coefficients(C_T_propeller: float, C_P_propeller: float) -> tuple[float, float]:
    """(C_T, C_P) for eqs. (17) and (21) from propeller-table coefficients defined by
    T = C_T'·ρ·n²·D⁴ and P = C_P'·ρ·n³·D⁵ (n in rev/s, D the diameter)."""
    return 4.0 * C_T_propeller / math.pi**3, 4.0 * C_P_propeller / math.pi**4


def _positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    positive_number(name, value, error=ParameterValueError, allow_zero=allow_zero)
