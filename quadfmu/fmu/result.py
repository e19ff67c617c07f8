"""The result of a run: time and every recorded variable as numpy arrays, with its metadata.

A `Result` carries what a reader of the numbers needs: the unit of each variable, the
parameter values the FMU ran with, the parameter set they came from, the FMU's identity
(GUID and path) and the run's settings. `to_csv` writes the numbers in the CSV format
`fmpy simulate --output-file` writes (a quoted header, one row per communication point,
each number printed so that it reads back bit for bit) and the metadata next to it as
``<file>.json``; `read_csv` reads both back. A CSV without the JSON (for example one written
by fmpy) reads too, with units from the FMU's variable table and no parameters.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from quadfmu.errors import ResultFileError, UnknownNameError
from quadfmu.files import write_text_atomically

METADATA_FORMAT = "quadfmu-result/1"


@dataclass(frozen=True)
class FMUIdentity:
    """Which FMU produced a result."""

    guid: str
    path: str
    model_name: str
    fmi_version: str
    generation_tool: str


class Result:
    """Time (s) and recorded variables of one run, by name: ``result["Z"]``, ``result.Z``.

    Attributes: `time`; `values` (name -> array, inputs n1..n4 first, then the outputs in
    the FMU's order); `units` (name -> unit, "" where dimensionless); `parameters` (name ->
    value the FMU ran with, including internal_step and formulation); `parameter_set` (its
    name, or None for the FMU's defaults); `fmu` (an FMUIdentity, or None when read from a
    CSV without metadata); `settings` (stop_time, step, formulation, input, ...).
    """

    def __init__(self, time, values: Mapping[str, np.ndarray], *,
                 units: Mapping[str, str] | None = None,
                 parameters: Mapping[str, float] | None = None,
                 parameter_set: str | None = None,
                 fmu: FMUIdentity | None = None,
                 settings: Mapping[str, object] | None = None):
        time = np.array(time, dtype=float)
        if time.ndim != 1:
            raise ValueError("time must be a 1-D array")
        arrays = {}
        for name, array in values.items():
            array = np.array(array, dtype=float)
            if array.shape != time.shape:
                raise ValueError(f"{name} has shape {array.shape}, time has {time.shape}")
            array.flags.writeable = False
            arrays[name] = array
        time.flags.writeable = False
        self.time = time
        self.values = arrays
        self.units = dict(units or {})
        self.parameters = dict(parameters or {})
        self.parameter_set = parameter_set
        self.fmu = fmu
        self.settings = dict(settings or {})

    # ---- access ----------------------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """The recorded variables, without time."""
        return tuple(self.values)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.values[name]
        except KeyError:
            raise UnknownNameError("variable", name, ("time", *self.values)) from None

    def __getattr__(self, name: str) -> np.ndarray:
        # Only called when normal lookup fails: result.X, result.phi, ...
        values = self.__dict__.get("values")
        if values is not None and name in values:
            return values[name]
        raise AttributeError(f"{type(self).__name__!s} has no attribute or variable {name!r}")

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self.values

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        span = f"{self.time[0]:g}..{self.time[-1]:g} s" if len(self) else "empty"
        return (f"<Result {len(self)} points, {span}, {len(self.values)} variables, "
                f"parameter set {self.parameter_set!r}>")

    def final(self) -> dict[str, float]:
        """Every variable at the last communication point, with "time"."""
        out = {"time": float(self.time[-1])}
        out.update({name: float(a[-1]) for name, a in self.values.items()})
        return out

    def at(self, t: float) -> dict[str, float]:
        """Every variable at the communication point t (s), with "time"."""
        i = int(np.argmin(np.abs(self.time - t)))
        if not math.isclose(self.time[i], t, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(f"t = {t:g} s is not a communication point of this result")
        out = {"time": float(self.time[i])}
        out.update({name: float(a[i]) for name, a in self.values.items()})
        return out

    # ---- export ----------------------------------------------------------------------

    def to_csv(self, path: str | Path) -> Path:
        """Writes the numbers to `path` and the metadata to `path` + ".json", each
        atomically (a reader sees the old file or the new one, never half of one)."""
        path = Path(path)
        columns = ["time", *self.values]
        lines = [",".join(f'"{c}"' for c in columns)]
        table = np.column_stack([self.time, *self.values.values()]) if self.values else \
            self.time[:, None]
        # repr() of a float is the shortest text that reads back to the same float.
        lines.extend(",".join(map(repr, row)) for row in table.tolist())
        write_text_atomically(path, "\n".join(lines) + "\n")
        write_text_atomically(metadata_path(path), json.dumps(self.metadata(), indent=2) + "\n")
        return path

    def metadata(self) -> dict:
        """Everything but the numbers, as JSON-ready data."""
        return {
            "format": METADATA_FORMAT,
            "units": self.units,
            "parameters": self.parameters,
            "parameter_set": self.parameter_set,
            "fmu": asdict(self.fmu) if self.fmu else None,
            "settings": self.settings,
        }

    def to_dataframe(self):
        """A pandas DataFrame with a time column and one column per variable; units and
        parameters in `df.attrs`. Needs pandas."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "Result.to_dataframe needs pandas: pip install pandas"
            ) from None
        df = pd.DataFrame({"time": self.time, **self.values})
        df.attrs["units"] = {"time": "s", **self.units}
        df.attrs["parameters"] = dict(self.parameters)
        df.attrs["parameter_set"] = self.parameter_set
        return df


def metadata_path(csv_path: str | Path) -> Path:
    """Where `Result.to_csv` puts the metadata of the CSV at `csv_path`."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_path.name + ".json")


@dataclass(frozen=True)
class CSVTable:
    """The numbers of a result CSV as read_table reads them: the column names, the units
    the header gave ("phi [deg]"), an (N, columns) array and each row's line in the file."""

    names: tuple[str, ...]
    units: dict[str, str]
    data: np.ndarray
    lines: np.ndarray

    def where(self, path, row: int, column: int) -> str:
        """"<path>, line L, column C (name)" of data[row, column], for a message."""
        return (f"{path}, line {int(self.lines[row])}, column {column + 1} "
                f"({self.names[column]})")


_HEADER_CELL = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(\[(?P<unit>[^\]]*)\])?\s*$")


def read_table(path: str | Path, *, error=ResultFileError) -> CSVTable:
    """The one reader of the CSV quadfmu writes (Result.to_csv, `quadfmu simulate
    --output`) and `fmpy simulate --output-file` writes, for quadfmu.read_csv and the
    viewer alike. The rules: UTF-8 (a byte-order mark is allowed); blank lines and lines
    starting with '#' are skipped; the header names the columns, quoted or not, each
    optionally with a unit in brackets ("phi [deg]"), no name empty or twice, 'time' first;
    then at least one row of as many numbers (nan and inf are numbers here; a reader that
    draws them refuses them). A file that breaks a rule raises `error(message)`, the
    message naming the file, its line and column."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None
    numbered = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise error(f"{path}: the file is empty; it needs a header row and data rows")
    rows = csv.reader((line for _, line in numbered), skipinitialspace=True)
    header_line = numbered[0][0]
    names, units = [], {}
    for column, cell in enumerate(next(rows), start=1):
        match = _HEADER_CELL.match(cell)
        name = match.group("name") if match else cell.strip()
        if not name:
            raise error(f"{path}, line {header_line}, column {column}: empty column name")
        if name in names:
            raise error(f"{path}, line {header_line}, column {column}: the column name "
                        f"{name!r} appears twice")
        names.append(name)
        if match and match.group("unit") is not None:
            units[name] = match.group("unit").strip()
    if names[0] != "time":
        raise error(f"{path}, line {header_line}: the first column must be 'time', "
                    f"not {names[0]!r}")
    data = np.empty((len(numbered) - 1, len(names)))
    for k, ((line, _), cells) in enumerate(zip(numbered[1:], rows, strict=True)):
        if len(cells) != len(names):
            raise error(f"{path}, line {line}: {len(cells)} values, but the header has "
                        f"{len(names)} columns")
        for column, cell in enumerate(cells):
            try:
                data[k, column] = float(cell)
            except ValueError:
                raise error(f"{path}, line {line}, column {column + 1} ({names[column]}): "
                            f"{cell.strip()!r} is not a number") from None
    if not len(data):
        raise error(f"{path}, line {header_line}: no data rows after the header")
    return CSVTable(tuple(names), units, data, np.array([n for n, _ in numbered[1:]]))


def read_metadata(csv_path: str | Path, *, error=ResultFileError) -> dict | None:
    """The metadata Result.to_csv writes beside a CSV (metadata_path), or None if there is
    none; `error(message)` naming the file if it is there but not quadfmu's."""
    meta_file = metadata_path(csv_path)
    if not meta_file.is_file():
        return None
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise error(f"{meta_file}: cannot read the metadata: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != METADATA_FORMAT:
        raise error(f"{meta_file}: not quadfmu result metadata")
    return meta


def read_csv(path: str | Path) -> Result:
    """A Result from a CSV written by `Result.to_csv`, `quadfmu simulate --output` or
    `fmpy simulate --output-file` (read_table's rules), with the metadata file when there
    is one. Units the header gives win over the metadata's and the variable table's."""
    path = Path(path)
    table = read_table(path)
    values = {name: table.data[:, j] for j, name in enumerate(table.names) if j > 0}
    meta = read_metadata(path)
    if meta is not None:
        fmu = FMUIdentity(**meta["fmu"]) if meta.get("fmu") else None
        return Result(table.data[:, 0], values, units={**meta.get("units", {}), **table.units},
                      parameters=meta.get("parameters", {}),
                      parameter_set=meta.get("parameter_set"), fmu=fmu,
                      settings=meta.get("settings", {}))
    return Result(table.data[:, 0], values,
                  units={**_table_units(table.names[1:]), **table.units},
                  settings={"source": f"CSV {path} (no metadata)"})


def _table_units(names) -> dict[str, str]:
    from quadfmu.fmu import variable_table

    table = {v["name"]: v.get("unit", "") for v in variable_table()["variable"]}
    return {name: table[name] for name in names if name in table}


