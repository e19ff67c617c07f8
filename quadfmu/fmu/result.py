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

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from quadfmu.errors import ResultFileError, UnknownNameError
from quadfmu.files import atomic_write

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


def read_csv(path: str | Path) -> Result:
    """A Result from a CSV written by `Result.to_csv`, `quadfmu simulate --output` or
    `fmpy simulate --output-file`, with the metadata file when there is one."""
    from quadfmu.fmu.inputs import read_numeric_csv

    path = Path(path)

    def error(p, message, *, line=None, column=None, column_name=None):
        where = str(p)
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column}" + (f" ({column_name})" if column_name else "")
        return ResultFileError(f"{where}: {message}")

    names, data, _ = read_numeric_csv(path, error=error)
    if names[0] != "time":
        raise ResultFileError(f"{path}, line 1: the first column must be 'time'")
    if len(set(names)) != len(names):
        raise ResultFileError(f"{path}, line 1: a column name appears twice")
    values = {name: data[:, j] for j, name in enumerate(names) if j > 0}

    meta_file = metadata_path(path)
    if meta_file.is_file():
        try:
            meta = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResultFileError(f"{meta_file}: cannot read the metadata: {exc}") from None
        if not isinstance(meta, dict) or meta.get("format") != METADATA_FORMAT:
            raise ResultFileError(f"{meta_file}: not quadfmu result metadata")
        fmu = FMUIdentity(**meta["fmu"]) if meta["fmu"] else None
        return Result(data[:, 0], values, units=meta["units"], parameters=meta["parameters"],
                      parameter_set=meta["parameter_set"], fmu=fmu, settings=meta["settings"])
    return Result(data[:, 0], values, units=_table_units(names[1:]),
                  settings={"source": f"CSV {path} (no metadata)"})


def _table_units(names) -> dict[str, str]:
    from quadfmu.fmu import variable_table

    table = {v["name"]: v.get("unit", "") for v in variable_table()["variable"]}
    return {name: table[name] for name in names if name in table}


def write_text_atomically(path: Path, text: str) -> None:
    """Writes text (UTF-8, newlines as \\n) to path with quadfmu.files.atomic_write."""
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8", newline="\n"))
