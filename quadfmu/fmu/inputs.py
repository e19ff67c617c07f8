"""Rotor-speed inputs in the forms a user gives them, checked and put in the form fmpy takes.

`simulate` accepts as ``rpm``:

- four numbers ``(n1, n2, n3, n4)``: constant speeds;
- a table of breakpoints, rows ``(t, n1, n2, n3, n4)`` (a list or an (N, 5) array), either
  ``interpolation="linear"`` (fmpy's own reading of an input table: a repeated time is a
  step) or ``"hold"`` (each row holds until the next);
- the path of a CSV file in the format ``fmpy simulate --input-file`` reads (a header
  ``"time","n1","n2","n3","n4"``, then one row of numbers per breakpoint), read like a
  linear table unless ``interpolation="hold"``;
- an (K, 4) numpy array: one row per communication step, row k applied from t_k to t_k+1;
- an fmpy input signal (a structured array with fields time, n1..n4);
- a callable ``f(t, outputs) -> (n1, n2, n3, n4)``, called at every communication point.

The FMU holds its inputs constant over a communication step (it cannot interpolate them),
so every form comes down to one value per step, taken at the step's start: a linear table
is sampled there, a held table gives the row in force there. Speeds are checked to be
finite and in [0, 1e5] rpm before the FMU sees them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadfmu.checks import finite_number
from quadfmu.errors import InputFileError, OptionError, RpmError, UnknownNameError
from quadfmu.fmu import variable_table

INPUT_NAMES = ("n1", "n2", "n3", "n4")

# The FMU's range for n1..n4, rpm, as fmu_src/Quadcopter/model.toml declares it for n1.
_N1 = next(v for v in variable_table()["variable"] if v["name"] == "n1")
RPM_MIN = float(_N1["min"])
RPM_MAX = float(_N1["max"])

INTERPOLATIONS = ("linear", "hold")

# Relative tolerance when comparing communication points, as fmpy's loop does
# (math.isclose's default): far below any step, far above the rounding of t0 + k*h.
TIME_RTOL = 1e-9


@dataclass(frozen=True)
class Constant:
    """Four rotor speeds held for the whole run."""

    rpm: tuple[float, float, float, float]

    def describe(self) -> str:
        return "constant " + " ".join(f"{n:g}" for n in self.rpm) + " rpm"


@dataclass(frozen=True)
class Table:
    """Breakpoints: times (N,) in s, non-decreasing, and speeds (N, 4) in rpm."""

    time: np.ndarray
    rpm: np.ndarray
    interpolation: str
    origin: str  # where the table came from, for the result's settings

    def describe(self) -> str:
        return f"{self.origin}, {len(self.time)} breakpoints, {self.interpolation}"

    def signal(self, grid: np.ndarray) -> np.ndarray:
        """The fmpy input signal (structured array time, n1..n4) for communication points
        `grid`: linear tables as they are, held tables resampled to one row per step."""
        if self.interpolation == "linear":
            return _structured(self.time, self.rpm)
        starts = grid[:-1] if len(grid) > 1 else grid
        # The row in force at each step's start: the last breakpoint at or before it.
        slack = TIME_RTOL * np.maximum(np.abs(starts), 1.0)
        index = np.searchsorted(self.time, starts + slack, side="right") - 1
        values = self.rpm[np.clip(index, 0, None)]
        return _structured(starts, values)


@dataclass(frozen=True)
class PerStep:
    """One row of speeds per communication step (K, 4)."""

    rpm: np.ndarray

    def describe(self) -> str:
        return f"array of {len(self.rpm)} per-step rows"

    def check_steps(self, steps: int) -> None:
        """RpmError unless there is one row for each of `steps` communication steps."""
        if len(self.rpm) != steps:
            raise RpmError(
                f"the rpm array has {len(self.rpm)} rows but the run has {steps} "
                "communication steps: give one row per step, or an (N, 5) table "
                "(t, n1, n2, n3, n4)"
            )

    def signal(self, grid: np.ndarray) -> np.ndarray:
        self.check_steps(len(grid) - 1)
        # Breakpoints exactly on the communication points, linearly interpolated: fmpy
        # then applies row k exactly at t_k (weights 0 and 1) and no input events arise.
        return _structured(grid[:-1], self.rpm)


@dataclass(frozen=True)
class Controller:
    """A callable f(t, outputs) -> (n1, n2, n3, n4), outputs a dict name -> value."""

    function: Callable

    def describe(self) -> str:
        name = getattr(self.function, "__qualname__", type(self.function).__name__)
        return f"callable {name}"


Schedule = Constant | Table | PerStep | Controller


def schedule(rpm, *, interpolation: str = "linear") -> Schedule:
    """The rotor-speed input `rpm` (any form of the module docstring), checked."""
    if interpolation not in INTERPOLATIONS:
        raise OptionError(
            f"interpolation must be one of {', '.join(INTERPOLATIONS)}, not {interpolation!r}"
        )
    if rpm is None:
        raise RpmError("no rotor speeds given: pass four rpm, a table, a file or a callable")
    if callable(rpm) and not isinstance(rpm, np.ndarray):
        return Controller(rpm)
    if isinstance(rpm, str | Path):
        table = read_input_file(rpm)
        return Table(table.time, table.rpm, interpolation, table.origin)
    if isinstance(rpm, np.ndarray) and rpm.dtype.names is not None:
        return _from_structured(rpm, interpolation)
    try:
        array = np.asarray(rpm, dtype=float)
    except (TypeError, ValueError):
        raise RpmError(
            f"cannot read rotor speeds from {type(rpm).__name__}: give four numbers, rows "
            "(t, n1, n2, n3, n4), a CSV file, a (K, 4) array or a callable"
        ) from None
    if array.shape == (4,):
        values = tuple(float(n) for n in array)
        for name, value in zip(INPUT_NAMES, values, strict=True):
            check_rpm(name, value)
        return Constant(values)  # type: ignore[arg-type]
    if array.ndim == 2 and array.shape[1] == 5 and array.shape[0] >= 1:
        return _table(array[:, 0], array[:, 1:], interpolation, "table")
    if array.ndim == 2 and array.shape[1] == 4 and array.shape[0] >= 1:
        _check_rows(array, lambda i: f"row {i}")
        return PerStep(array.copy())
    raise RpmError(
        f"rotor speeds of shape {array.shape}: give four numbers, rows (t, n1, n2, n3, n4), "
        "or a (K, 4) array with one row per communication step"
    )


def check_rpm(name: str, value, where: str = "") -> float:
    """`value` as a float if it is a valid rotor speed, else RpmError naming it; `where`
    ("at t = 1 s", "in row 3") says where the value came from."""
    number = finite_number(name, value, error=RpmError, where=where, unit="rpm")
    where = f" {where}" if where else ""
    if not RPM_MIN <= number <= RPM_MAX:
        raise RpmError(
            f"{name} = {number:g} rpm{where} is out of range: rotor speeds must be in "
            f"[{RPM_MIN:g}, {RPM_MAX:g}] rpm"
        )
    return number


def disturbance_names() -> tuple[str, ...]:
    """The FMU's inputs other than the rotor speeds (wind, external force and torque),
    from fmu_src/Quadcopter/model.toml."""
    from quadfmu.fmu import variable_table

    return tuple(v["name"] for v in variable_table()["variable"]
                 if v["causality"] == "input" and v["name"] not in INPUT_NAMES)


def controller_inputs(value, t: float) -> dict[str, float]:
    """What a controller returned at time t, checked, as FMU input name -> value: four rotor
    speeds (n1, n2, n3, n4), or a mapping with n1..n4 and any disturbance inputs (e.g.
    {"n1": ..., ..., "Fx_E": 1.0} for a gust)."""
    if not isinstance(value, Mapping):
        return dict(zip(INPUT_NAMES, check_controller_output(value, t), strict=True))
    missing = [n for n in INPUT_NAMES if n not in value]
    if missing:
        raise RpmError(f"the rpm callable returned a mapping without {', '.join(missing)} at "
                       f"t = {t:g} s")
    out = dict(zip(INPUT_NAMES, check_controller_output([value[n] for n in INPUT_NAMES], t),
                   strict=True))
    others = disturbance_names()
    for name, raw in value.items():
        if name in INPUT_NAMES:
            continue
        if name not in others:
            raise UnknownNameError("input", name, (*INPUT_NAMES, *others))
        try:
            number = float(raw)
        except (TypeError, ValueError):
            raise RpmError(f"the rpm callable returned {name} = {raw!r} at t = {t:g} s; "
                           "it must be a number") from None
        if not math.isfinite(number):
            raise RpmError(f"the rpm callable returned {name} = {number} at t = {t:g} s; "
                           "it must be finite")
        out[name] = number
    return out


def check_controller_output(value, t: float) -> list[float]:
    """The four rotor speeds a controller returned at time t, checked."""
    try:
        values = [float(v) for v in value]
    except (TypeError, ValueError):
        raise RpmError(
            f"the rpm callable returned {value!r} at t = {t:g} s; it must return four numbers"
        ) from None
    if len(values) != 4:
        raise RpmError(
            f"the rpm callable returned {len(values)} values at t = {t:g} s; "
            "it must return four (n1, n2, n3, n4)"
        )
    where = f"from the rpm callable at t = {t:g} s"
    return [check_rpm(n, v, where) for n, v in zip(INPUT_NAMES, values, strict=True)]


def _check_rows(rpm: np.ndarray, where: Callable[[int], str]) -> None:
    bad = ~np.isfinite(rpm) | (rpm < RPM_MIN) | (rpm > RPM_MAX)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        check_rpm(INPUT_NAMES[j], rpm[i, j], f"in {where(int(i))}")


def _table(time, rpm, interpolation: str, origin: str) -> Table:
    time = np.array(time, dtype=float)
    rpm = np.array(rpm, dtype=float)
    if not np.isfinite(time).all():
        i = int(np.flatnonzero(~np.isfinite(time))[0])
        raise RpmError(f"time of breakpoint {i} is {time[i]}: times must be finite")
    decreasing = np.flatnonzero(np.diff(time) < 0)
    if decreasing.size:
        i = int(decreasing[0]) + 1
        raise RpmError(
            f"breakpoint {i} has time {time[i]:g} s, earlier than {time[i - 1]:g} s "
            "before it: times must not decrease"
        )
    _check_rows(rpm, lambda i: f"breakpoint {i} (t = {time[i]:g} s)")
    return Table(time, rpm, interpolation, origin)


def _from_structured(signal: np.ndarray, interpolation: str) -> Table:
    names = signal.dtype.names
    if names[0] != "time":
        raise RpmError(f"an input signal's first field must be 'time', not {names[0]!r}")
    missing = [n for n in INPUT_NAMES if n not in names]
    if missing:
        raise RpmError(f"the input signal has no field {', '.join(missing)}")
    extra = [n for n in names[1:] if n not in INPUT_NAMES]
    if extra:
        raise RpmError(
            f"the input signal has field {extra[0]!r}; the FMU's inputs are n1, n2, n3, n4"
        )
    rpm = np.column_stack([signal[n] for n in INPUT_NAMES])
    return _table(signal["time"], rpm, interpolation, "input signal")


def _structured(time: np.ndarray, rpm: np.ndarray) -> np.ndarray:
    dtype = [("time", np.float64)] + [(n, np.float64) for n in INPUT_NAMES]
    out = np.empty(len(time), dtype=dtype)
    out["time"] = time
    for j, name in enumerate(INPUT_NAMES):
        out[name] = rpm[:, j]
    return out


# ---- the fmpy input-file format ---------------------------------------------------------


def read_numeric_csv(
    path: str | Path, error=InputFileError
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Header names, an (N, columns) float array and each row's line number in the file,
    from a CSV in fmpy's format: a header of (optionally double-quoted) names, then rows of
    numbers. Blank lines are skipped. Raises
    `error(path, message, line=..., column=..., column_name=...)`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error(path, "no such file") from None
    except UnicodeDecodeError as exc:
        raise error(path, f"not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise error(path, f"cannot read: {exc.strerror}") from None
    lines = text.splitlines()
    header_no = next((i for i, line in enumerate(lines) if line.strip()), None)
    if header_no is None:
        raise error(path, "the file is empty; it needs a header row and data rows")
    names = []
    for col, cell in enumerate(lines[header_no].split(","), start=1):
        name = cell.strip()
        if len(name) >= 2 and name[0] == name[-1] == '"':
            name = name[1:-1].strip()
        if not name:
            raise error(path, "empty column name", line=header_no + 1, column=col)
        names.append(name)
    rows = []
    for i in range(header_no + 1, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(names):
            raise error(
                path, f"{len(cells)} values, but the header has {len(names)} columns",
                line=i + 1,
            )
        row = []
        for col, cell in enumerate(cells, start=1):
            try:
                row.append(float(cell))
            except ValueError:
                raise error(
                    path, f"{cell.strip()!r} is not a number",
                    line=i + 1, column=col, column_name=names[col - 1],
                ) from None
        rows.append((i + 1, row))
    if not rows:
        raise error(path, "no data rows after the header", line=header_no + 1)
    data = np.array([r for _, r in rows], dtype=float)
    line_numbers = np.array([n for n, _ in rows])
    return names, data, line_numbers


def read_input_file(path: str | Path) -> Table:
    """A rotor-speed table from a CSV file in `fmpy simulate --input-file` format, checked:
    first column time (s, finite, not decreasing), then n1..n4 in any order (rpm, finite,
    in [0, 1e5]). Errors name the line and column."""
    from quadfmu.errors import closest

    path = Path(path)
    names, data, line_numbers = read_numeric_csv(path)
    if names[0] != "time":
        raise InputFileError(
            path, f"the first column must be 'time', not {names[0]!r}", line=1, column=1
        )
    seen = {}
    for col, name in enumerate(names[1:], start=2):
        if name not in INPUT_NAMES:
            hint = closest(name, INPUT_NAMES)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            raise InputFileError(
                path, f"unknown column {name!r}: the FMU's inputs are n1, n2, n3, n4"
                + suggestion, line=1, column=col,
            )
        if name in seen:
            raise InputFileError(
                path, f"column {name!r} appears twice (also column {seen[name]})",
                line=1, column=col,
            )
        seen[name] = col
    missing = [n for n in INPUT_NAMES if n not in seen]
    if missing:
        raise InputFileError(path, f"no column for {', '.join(missing)}", line=1)

    def fail(row: int, col: int, message: str):
        raise InputFileError(
            path, message, line=int(line_numbers[row]), column=col + 1,
            column_name=names[col],
        )

    time = data[:, 0]
    for row in np.flatnonzero(~np.isfinite(time)):
        fail(row, 0, f"time {time[row]} is not finite")
    for row in np.flatnonzero(np.diff(time) < 0) + 1:
        fail(row, 0, f"time {time[row]:g} s is earlier than {time[row - 1]:g} s on line "
                     f"{int(line_numbers[row - 1])}: times must not decrease")
    columns = [seen[n] - 1 for n in INPUT_NAMES]
    rpm = data[:, columns]
    bad = ~np.isfinite(rpm) | (rpm < RPM_MIN) | (rpm > RPM_MAX)
    if bad.any():
        row, j = (int(x) for x in np.argwhere(bad)[0])
        fail(row, columns[j], f"{rpm[row, j]:g} rpm is out of range: rotor speeds must be "
                              f"finite and in [{RPM_MIN:g}, {RPM_MAX:g}] rpm")
    return Table(time.copy(), np.ascontiguousarray(rpm), "linear", f"file {path}")


# ---- communication points ---------------------------------------------------------------


def time_grid(stop_time: float, step: float, start_time: float = 0.0) -> np.ndarray:
    """The communication points fmpy's co-simulation loop visits: t0 + k*h while below the
    stop time (compared with math.isclose), then one shorter step to the stop time if it is
    not a whole number of steps away. Time is never accumulated."""
    span = stop_time - start_time
    # Points certainly inside the run, vectorised; the last few follow fmpy's loop exactly.
    safe = max(int(span / step * (1.0 - 1e-6)) - 1, 0)
    points = list(start_time + np.arange(safe + 1) * step)
    k = safe
    time = points[-1]
    while not (time > stop_time or math.isclose(time, stop_time)):
        regular = start_time + (k + 1) * step
        nxt = regular
        if nxt > stop_time and not math.isclose(nxt, stop_time):
            nxt = stop_time
        points.append(nxt)
        time = nxt
        if math.isclose(time, regular):
            k += 1
    return np.array(points, dtype=float)

