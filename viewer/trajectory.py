"""A run as the viewer sees it: a time array and named arrays, from any source.

The viewer takes a plain `Trajectory` so that it works the same whether the run came from
`quadfmu.simulate(...)`, from a CSV written by `quadfmu simulate`, from fmpy directly, or
from a dict of arrays. Runs the viewer makes itself go through quadfmu.simulate, and
parameter sets through quadfmu.load_parameter_set. Names are the FMU's (X Y Z [m], phi
theta psi [rad], qw qx qy qz, U1 [N], U2 U3 U4 [N.m]) plus the inputs n1..n4 [rpm] where
the source has them. What a source lacks stays absent: the viewer shows what is there
and derives no rotor speeds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import quadfmu
from quadfmu.errors import TrajectoryError
from quadfmu.fmu.result import read_metadata, read_table
from quadfmu.fmu.simulation import output_names
from quadfmu.model.paper import CASES

from .frames import quaternion_from_euler
from .series import IMU_ACCEL, IMU_GYRO

POSITION = ("X", "Y", "Z")
ATTITUDE = ("phi", "theta", "psi")
QUATERNION = ("qw", "qx", "qy", "qz")
RPM = ("n1", "n2", "n3", "n4")
CONTROLS = ("U1", "U2", "U3", "U4")
VELOCITY = ("Xdot", "Ydot", "Zdot", "p", "q", "r", "u", "v", "w")
# What a run of the GNC system carries beside the plant's outputs (`quadfmu system
# QuadGNC.ssp` records them, quadfmu.cli.system.gnc_record): the estimator's pose, where the
# scene draws the estimated vehicle, and the raw IMU the plots hold against the truth.
ESTIMATE = "estimator."
ESTIMATE_POSITION = tuple(ESTIMATE + n for n in POSITION)
ESTIMATE_ATTITUDE = tuple(ESTIMATE + n for n in ATTITUDE)
ESTIMATE_QUATERNION = tuple(ESTIMATE + n for n in QUATERNION)
# Every name a run may carry: the inputs and every output of the FMU (its table's order).
THROTTLE = ("throttle1", "throttle2", "throttle3", "throttle4")  # inputs of input_mode 2
NAMES = tuple(dict.fromkeys(POSITION + ATTITUDE + QUATERNION + RPM + THROTTLE + CONTROLS
                            + VELOCITY + output_names() + ESTIMATE_POSITION
                            + ESTIMATE_ATTITUDE + ESTIMATE_QUATERNION + IMU_ACCEL + IMU_GYRO))

# Two samples closer than this in time are the same communication point, s.
TIME_TOLERANCE = 1e-9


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
        _check_finite("time", self.time, self.time)
        if np.any(np.diff(self.time) <= 0):
            raise TrajectoryError("time must increase from sample to sample")
        values = {}
        for name, array in self.values.items():
            array = np.asarray(array, dtype=float)
            if array.shape != self.time.shape:
                raise TrajectoryError(
                    f"{name!r} has {array.size} samples, time has {self.time.size}"
                )
            if name in DRAWN:
                _check_finite(name, array, self.time)
            values[name] = array
        self.values = values
        missing = [n for n in POSITION if n not in values]
        if missing:
            raise TrajectoryError(f"no position to show: missing {', '.join(missing)}")
        if not _add_quaternion(values, ATTITUDE, QUATERNION):
            raise TrajectoryError("no attitude to show: need qw qx qy qz or phi theta psi")
        if self.has(*ESTIMATE_POSITION) and not _add_quaternion(values, ESTIMATE_ATTITUDE,
                                                                 ESTIMATE_QUATERNION):
            raise TrajectoryError("an estimated position without an estimated attitude: need "
                                  "estimator.qw .. qz or estimator.phi theta psi")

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

    def has_estimate(self) -> bool:
        """Whether the run carries an estimated pose (the GNC system's), the ghost's."""
        return self.has(*ESTIMATE_POSITION, *ESTIMATE_QUATERNION)

    def estimated_positions(self) -> np.ndarray:
        """(N, 3) the estimator's CoG positions, m (has_estimate)."""
        return np.column_stack([self.values[n] for n in ESTIMATE_POSITION])

    def estimated_quaternions(self) -> np.ndarray:
        """(N, 4) the estimator's scalar-first attitude quaternions (has_estimate)."""
        return np.column_stack([self.values[n] for n in ESTIMATE_QUATERNION])

    def index_at(self, t: float) -> int:
        """The last sample at or before time t (clamped to the run)."""
        i = int(np.searchsorted(self.time, t + TIME_TOLERANCE, side="right")) - 1
        return min(max(i, 0), len(self) - 1)

    def sample(self, i: int) -> dict[str, float]:
        """Every value of sample i, with its time under "time"."""
        out = {name: float(a[i]) for name, a in self.values.items()}
        out["time"] = float(self.time[i])
        return out


def _add_quaternion(values: dict, attitude, quaternion) -> bool:
    """Adds the quaternion (names `quaternion`) from the Euler angles where only they are
    there; False where neither is. The attitude is drawn from a quaternion; Euler angles
    give the same R (eq. 7)."""
    if all(n in values for n in quaternion):
        return True
    if not all(n in values for n in attitude):
        return False
    q = quaternion_from_euler(*(values[n] for n in attitude))
    for i, n in enumerate(quaternion):
        values[n] = q[:, i]
    return True


# The outputs that place the vehicle (and the estimated one): a NaN in one cannot be drawn.
# (Others may be NaN on purpose: a live flight's setpoints are NaN in open loop.)
DRAWN = frozenset({*POSITION, *ATTITUDE, *QUATERNION, *ESTIMATE_POSITION, *ESTIMATE_ATTITUDE,
                   *ESTIMATE_QUATERNION})


def _check_finite(name: str, array: np.ndarray, time: np.ndarray) -> None:
    """TrajectoryError naming the column and the first sample that is NaN or infinite:
    neither the scene nor an exported page can place the vehicle there."""
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(f"{name!r} is {array[k]} at sample {k + 1} (t = {time[k]:g} s)"
                              f"{f' and {bad.size - 1} more' if bad.size > 1 else ''}: "
                              "the viewer draws finite numbers only")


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


def read_csv(path: str | Path, *, parameters: Mapping | None = None) -> Trajectory:
    """The CSV `quadfmu simulate` (or `fmpy simulate`) writes, read by quadfmu's one reader
    of it (quadfmu.result.read_table: a header row naming the columns, "time" first and
    output names, optionally with a unit in brackets, e.g. "phi [deg]"; then one row of
    numbers per communication point; blank lines and lines starting with '#' skipped), with
    the metadata beside it (NAME.csv.json) for units and parameters. Angles given in
    degrees are converted to radians; a drawn value that is not finite is refused."""
    path = Path(path)
    table = read_table(path, error=TrajectoryError)
    meta = read_metadata(path, error=TrajectoryError) or {}
    units = {**meta.get("units", {}), **table.units}
    for column, name in enumerate(table.names):
        if name in DRAWN | {"time"}:
            bad = np.flatnonzero(~np.isfinite(table.data[:, column]))
            if bad.size:
                row = int(bad[0])
                raise TrajectoryError(f"{table.where(path, row, column)}: not a finite "
                                      f"number: {str(table.data[row, column])!r}")
    columns = {}
    for column, name in enumerate(table.names):
        values = table.data[:, column]
        if str(units.get(name, "")).lower() in ("deg", "degree", "degrees"):
            values = np.radians(values)
        columns[name] = values
    time = columns.pop("time")
    params = parameters_from(parameters or {})
    params.update(parameters_from(meta.get("parameters") or {}))
    return Trajectory(time, columns, params, label=path.name)


def load_parameter_set(name_or_path: str | Path = "paper") -> dict[str, float]:
    """A parameter set's values by name ("paper", "os4", ...) or TOML path (quadfmu's)."""
    return dict(quadfmu.load_parameter_set(name_or_path).values())


def simulate_run(
    rpm,
    *,
    stop_time: float = 5.0,
    step: float = 0.01,
    parameter_set: str | Path = "paper",
    fmu: str | Path | None = None,
    label: str = "",
) -> Trajectory:
    """A run of the FMU through quadfmu.simulate (rotor speeds as simulate takes them),
    with the parameters it used."""
    result = quadfmu.simulate(rpm, stop_time=stop_time, step=step,
                              parameter_set=parameter_set, fmu=fmu)
    return from_result(result, label=label)


def paper_case(trajectory: Trajectory) -> int | None:
    """The Table 1 case a run flies (constant rotor speeds equal to one of the four), or
    None: where the paper has fits of that case (quadfmu.paper.FITS), the plots show them."""
    if not trajectory.has(*RPM):
        return None
    rpm = np.array([trajectory[n] for n in RPM])
    if not np.all(rpm == rpm[:, :1]):
        return None
    for case, speeds in CASES.items():
        if tuple(float(n) for n in rpm[:, 0]) == speeds:
            return case
    return None
