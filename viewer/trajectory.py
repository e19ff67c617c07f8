"""A run as the viewer sees it: a time array and named arrays, from any source.

The viewer takes a plain `Trajectory` so that it works the same whether the run came from
`quadfmu.simulate(...)`, from a CSV written by `quadfmu simulate`, from fmpy directly, or
from a dict of arrays. Names are the FMU's (X Y Z [m], phi theta psi [rad], qw qx qy qz,
U1 [N], U2 U3 U4 [N.m]) plus the inputs n1..n4 [rpm] where the source has them. What a
source lacks stays absent: the viewer shows what is there and derives no rotor speeds.
"""

from __future__ import annotations

import csv
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .frames import quaternion_from_euler

POSITION = ("X", "Y", "Z")
ATTITUDE = ("phi", "theta", "psi")
QUATERNION = ("qw", "qx", "qy", "qz")
RPM = ("n1", "n2", "n3", "n4")
CONTROLS = ("U1", "U2", "U3", "U4")
VELOCITY = ("Xdot", "Ydot", "Zdot", "p", "q", "r", "u", "v", "w")
NAMES = POSITION + ATTITUDE + QUATERNION + RPM + CONTROLS + VELOCITY

# The vehicle parameters the viewer draws with: arm length and the thrust and drag factors.
DRAWING_PARAMETERS = ("l", "b", "d")

# Where quadfmu keeps its parameter sets; read directly only when quadfmu.parameters is absent.
PARAMETER_SETS = Path(__file__).resolve().parent.parent / "quadfmu" / "parameter_sets"

# Two samples closer than this in time are the same communication point, s.
TIME_TOLERANCE = 1e-9


class TrajectoryError(ValueError):
    """A run the viewer cannot show (no time, no position, ragged arrays, bad CSV)."""


@dataclass
class Trajectory:
    """Samples of one run: `time` (s, increasing) and arrays by output name."""

    time: np.ndarray
    values: dict[str, np.ndarray]
    parameters: dict[str, float] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        if self.time.ndim != 1 or self.time.size == 0:
            raise TrajectoryError("a trajectory needs a non-empty 1-D time array")
        if np.any(np.diff(self.time) <= 0):
            raise TrajectoryError("time must increase from sample to sample")
        values = {}
        for name, array in self.values.items():
            array = np.asarray(array, dtype=float)
            if array.shape != self.time.shape:
                raise TrajectoryError(
                    f"{name!r} has {array.size} samples, time has {self.time.size}"
                )
            values[name] = array
        self.values = values
        missing = [n for n in POSITION if n not in values]
        if missing:
            raise TrajectoryError(f"no position to show: missing {', '.join(missing)}")
        if not all(n in values for n in QUATERNION):
            if not all(n in values for n in ATTITUDE):
                raise TrajectoryError("no attitude to show: need qw qx qy qz or phi theta psi")
            # The attitude is drawn from a quaternion; Euler angles give the same R (eq. 7).
            q = quaternion_from_euler(values["phi"], values["theta"], values["psi"])
            for i, n in enumerate(QUATERNION):
                values[n] = q[:, i]

    def __len__(self) -> int:
        return self.time.size

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        return self.values[name]

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self.values

    def has(self, *names: str) -> bool:
        return all(n in self.values for n in names)

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    def positions(self) -> np.ndarray:
        """(N, 3) CoG positions in the E-frame, m."""
        return np.column_stack([self.values[n] for n in POSITION])

    def quaternions(self) -> np.ndarray:
        """(N, 4) scalar-first attitude quaternions."""
        return np.column_stack([self.values[n] for n in QUATERNION])

    def index_at(self, t: float) -> int:
        """The last sample at or before time t (clamped to the run)."""
        i = int(np.searchsorted(self.time, t + TIME_TOLERANCE, side="right")) - 1
        return min(max(i, 0), len(self) - 1)

    def sample(self, i: int) -> dict[str, float]:
        """Every value of sample i, with its time under "time"."""
        out = {name: float(a[i]) for name, a in self.values.items()}
        out["time"] = float(self.time[i])
        return out


def _get(source, name: str):
    """source[name] or source.name, or None when the source has no such output."""
    try:
        return source[name]
    except (KeyError, IndexError, TypeError, ValueError):
        pass
    try:
        return getattr(source, name)
    except AttributeError:
        return None


def _structured_names(source) -> tuple[str, ...] | None:
    dtype = getattr(source, "dtype", None)
    return getattr(dtype, "names", None) if dtype is not None else None


def from_result(source, *, parameters: Mapping | None = None, label: str = "") -> Trajectory:
    """A Trajectory from a simulation result of any of the supported shapes.

    Accepted: a Trajectory; a dict of arrays with "time"; an fmpy result (numpy
    structured array); or any object with `.time` whose outputs are reachable as
    `result["X"]` or `result.X` (the quadfmu API's result, a pandas DataFrame).
    The parameters used, where the source carries them (`.parameters`), come along.
    """
    if isinstance(source, Trajectory):
        return source
    names = _structured_names(source)
    time = _get(source, "time")
    if time is None:
        raise TrajectoryError("the result has no time array")
    values = {}
    candidates = names if names is not None else NAMES
    for name in candidates:
        if name == "time":
            continue
        array = _get(source, name)
        if array is None or callable(array):
            continue
        values[name] = np.asarray(array, dtype=float)
    params = dict(parameters_from(getattr(source, "parameters", None) or {}))
    params.update(parameters_from(parameters or {}))
    return Trajectory(np.asarray(time, dtype=float), values, params, label)


def parameters_from(mapping) -> dict[str, float]:
    """Plain floats from a mapping of name -> number, {"value": x}, or an object with .value."""
    out = {}
    items = mapping.items() if hasattr(mapping, "items") else []
    for name, value in items:
        if isinstance(value, Mapping):
            value = value.get("value")
        elif hasattr(value, "value"):
            value = value.value
        try:
            out[str(name)] = float(value)
        except (TypeError, ValueError):
            continue
    return out


_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]+?)\s*(\[(?P<unit>[^\]]*)\])?\s*$")


def read_csv(path: str | Path, *, parameters: Mapping | None = None) -> Trajectory:
    """The CSV `quadfmu simulate` (or `fmpy simulate`) writes: a header row naming the
    columns ("time" and output names, optionally with a unit in brackets, e.g. "phi [deg]"),
    then one row of numbers per communication point. Lines starting with '#' are skipped.
    Angles given in degrees are converted to radians."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise TrajectoryError(f"cannot read {path}: {exc.strerror}") from None
    rows = [r for r in csv.reader(line for line in text.splitlines() if not line.startswith("#"))]
    rows = [r for r in rows if r]
    if len(rows) < 2:
        raise TrajectoryError(f"{path}: needs a header row and at least one data row")
    names, units = [], []
    for cell in rows[0]:
        match = _HEADER.match(cell)
        names.append(match.group("name") if match else cell.strip())
        units.append((match.group("unit") or "").strip() if match else "")
    if "time" not in names:
        raise TrajectoryError(f"{path}: no 'time' column in the header")
    data = np.empty((len(rows) - 1, len(names)))
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) != len(names):
            raise TrajectoryError(
                f"{path}, line {line_no}: {len(row)} values, the header has {len(names)}"
            )
        for col, cell in enumerate(row):
            try:
                data[line_no - 2, col] = float(cell)
            except ValueError:
                raise TrajectoryError(
                    f"{path}, line {line_no}, column {col + 1} ({names[col]}): "
                    f"not a number: {cell!r}"
                ) from None
    sidecar = _sidecar(path)
    sidecar_units = sidecar.get("units", {}) if isinstance(sidecar.get("units"), dict) else {}
    columns = {}
    for col, (name, unit) in enumerate(zip(names, units, strict=True)):
        values = data[:, col]
        unit = unit or str(sidecar_units.get(name, ""))
        if unit.lower() in ("deg", "degree", "degrees"):
            values = np.radians(values)
        columns[name] = values
    time = columns.pop("time")
    params = parameters_from(parameters or {})
    params.update(parameters_from(sidecar.get("parameters") or {}))
    return Trajectory(time, columns, params, label=path.name)


def _sidecar(csv_path: Path) -> dict:
    """The metadata `quadfmu simulate` writes beside its CSV (NAME.csv.json), if any:
    the units and the parameters the run used."""
    path = csv_path.with_name(csv_path.name + ".json")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def load_parameter_set(name_or_path: str | Path = "paper") -> dict[str, float]:
    """A parameter set's values by name ("paper", "os4", ...) or TOML path, read by
    quadfmu.parameters (the one reader of that format) where it is importable."""
    try:
        from quadfmu.parameters import load
    except ImportError:
        return _read_parameter_toml(name_or_path)
    return dict(load(name_or_path).values())


def _read_parameter_toml(name_or_path: str | Path) -> dict[str, float]:
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = PARAMETER_SETS / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in PARAMETER_SETS.glob("*.toml"))
        raise TrajectoryError(
            f"unknown parameter set {str(name_or_path)!r} (known: {', '.join(known)})"
        )
    with path.open("rb") as f:
        data = tomllib.load(f)
    if "parameters" not in data:
        raise TrajectoryError(f"{path}: no [parameters] table")
    return parameters_from(data["parameters"])


def simulate_with_fmpy(
    rpm: tuple[float, float, float, float],
    *,
    stop_time: float = 5.0,
    step: float = 0.01,
    parameters: Mapping[str, float] | None = None,
    fmu_path: str | Path | None = None,
    label: str = "",
) -> Trajectory:
    """Runs the FMU with constant rotor speeds through fmpy (the viewer's own source of a
    run while no result is handed to it). The rotor speeds are added as n1..n4."""
    import fmpy

    from quadfmu.fmu import ensure_fmu

    fmu = str(ensure_fmu(fmu_path))
    params = dict(parameters or {})
    start_values = {f"n{i + 1}": float(n) for i, n in enumerate(rpm)}
    start_values.update({k: v for k, v in params.items() if k in _fmu_parameter_names(fmu)})
    result = fmpy.simulate_fmu(
        fmu, stop_time=stop_time, output_interval=step, start_values=start_values
    )
    trajectory = from_result(result, parameters=params, label=label)
    for i, n in enumerate(rpm):
        trajectory.values[f"n{i + 1}"] = np.full(len(trajectory), float(n))
    return trajectory


def _fmu_parameter_names(fmu: str) -> set[str]:
    import fmpy

    md = fmpy.read_model_description(fmu)
    return {v.name for v in md.modelVariables if v.causality == "parameter"}


def hover_rpm(parameters: Mapping[str, float]) -> float:
    """The rotor speed at which U1 = m·g with all four rotors equal (eq. 16), rpm."""
    omega = math.sqrt(parameters["m"] * parameters["g"] / (4.0 * parameters["b"]))
    return omega * 30.0 / math.pi
