"""What a batch is given, checked against the ranges of the Quadcopter's table
(fmu_src/Quadcopter/model.toml) and packed into the library's rows: parameters over a set's
values, initial states, formulations, input rows and the stop limits (the C loop only
computes)."""

from __future__ import annotations

import math

import numpy as np

from quadfmu import fmu as fmu_module
from quadfmu.batch.library import (
    DISTURBANCE_NAMES,
    INITIAL_NAMES,
    N_INPUTS,
    PARAMETER_NAMES,
)
from quadfmu.checks import positive_number
from quadfmu.errors import OptionError, ParameterValueError, RpmError, UnknownNameError


def parameter_defaults(param_set: str = "paper") -> dict[str, float]:
    """Every batch parameter: the set's values over the table's defaults (the extensions
    beyond the paper, which a set may leave out, off)."""
    from quadfmu.model import parameters as parameter_sets

    rows = _table_rows()
    base = {name: float(rows[name]["start"]) for name in PARAMETER_NAMES}
    base.update(parameter_sets.load(param_set).values())
    return base


def _table_rows() -> dict[str, dict]:
    return {v["name"]: v for v in fmu_module.variable_table()["variable"]}


def _check_range(kind: str, name: str, values: np.ndarray, row: dict, error=ParameterValueError):
    bad = ~np.isfinite(values)
    low, high = row.get("min"), row.get("max")
    if low is not None:
        bad |= (values <= low) if row.get("min_exclusive") else (values < low)
    if high is not None:
        bad |= values > high
    if np.any(bad):
        index = np.unravel_index(int(np.argmax(bad)), values.shape)
        where = f"[{', '.join(map(str, index))}]" if values.ndim else ""
        limits = []
        if low is not None:
            limits.append(f"{'>' if row.get('min_exclusive') else '>='} {low:g}")
        if high is not None:
            limits.append(f"<= {high:g}")
        unit = f" {row['unit']}" if row.get("unit") else ""
        rule = " and ".join(["finite", *limits]) + unit
        raise error(f"{kind} {name}{where} = {float(values[index])!r} must be {rule}")


def _per_vehicle(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise OptionError(f"{name} must be a scalar or an array of {n} values, "
                          f"got shape {arr.shape}")
    return arr


def _rows(kind: str, value, width: int, error=OptionError) -> np.ndarray:
    """An input given as (width,), (N, width) or (N, K, width), as (N or 1, K, width)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, None, :]
    elif arr.ndim == 2:
        arr = arr[:, None, :]
    if arr.ndim != 3 or arr.shape[2] != width:
        raise error(f"{kind} must have {width} values per vehicle and row: shape ({width},), "
                    f"(N, {width}) or (N, K, {width}), got {np.shape(value)}")
    return arr


def _vehicle_count(arrays, params, initial, formulation) -> int:
    sizes = {a.shape[0] for a in arrays} - {1}
    for source in (params or {}), (initial or {}):
        sizes |= {np.size(v) for v in source.values()} - {1}
    sizes |= {np.size(formulation)} - {1}
    if len(sizes) > 1:
        raise OptionError(f"inputs disagree on the number of vehicles: {sorted(sizes)}")
    return sizes.pop() if sizes else 1


def _input_rows(rpm: np.ndarray, disturbances: dict[str, np.ndarray], n: int) -> np.ndarray:
    """(n or 1, K, N_INPUTS): every input broadcast to the vehicles and the K rows of the
    longest; one vehicle's rows when every input is the same for all (quad_batch_run's
    `shared`)."""
    parts = [rpm, *(disturbances.get(name) for name in DISTURBANCE_NAMES)]
    counts = {a.shape[1] for a in parts if a is not None} - {1}
    if len(counts) > 1:
        raise OptionError(f"rpm and disturbance schedules disagree on their rows: "
                          f"{sorted(counts)}")
    k = counts.pop() if counts else 1
    m = n if any(a is not None and a.shape[0] > 1 for a in parts) else 1
    rows = np.zeros((m, k, N_INPUTS))  # absent disturbances: zero
    at = 0
    for a, width in zip(parts, (4, 3, 3, 3), strict=True):
        if a is not None:
            rows[:, :, at:at + width] = np.broadcast_to(a, (m, k, width))
        at += width
    return rows


def _vehicle_table(kind: str, given, names, base, n: int, ranges) -> np.ndarray:
    """(n or 1, len(names)): `base` (one value per name) in every row, then the columns
    `given` names, each checked against its row of `ranges` (None: finite is enough); one
    row when no given value differs between the vehicles (quad_batch_run's `shared`)."""
    unknown = set(given) - set(names)
    if unknown:
        raise UnknownNameError(kind, sorted(unknown)[0], names)
    m = n if any(np.ndim(v) > 0 for v in given.values()) else 1
    table = np.empty((m, len(names)))
    table[:] = base
    for j, name in enumerate(names):
        if name in given:
            column = _per_vehicle(name, given[name], m)
            _check_range(kind, name, column, {} if ranges is None else ranges[name])
            table[:, j] = column
    return table


def _parameter_rows(params, param_set: str, n: int) -> tuple[np.ndarray, dict]:
    """(n or 1, parameters) over the set's values (checked when it was read), and name ->
    the n vehicles' values."""
    base = parameter_defaults(param_set)
    par = _vehicle_table("parameter", params or {}, PARAMETER_NAMES,
                         [base[name] for name in PARAMETER_NAMES], n, _table_rows())
    return par, {name: np.broadcast_to(par[:, j], (n,)) for j, name in enumerate(PARAMETER_NAMES)}


def _initial_rows(initial, n: int) -> np.ndarray:
    """(n or 1, initial values), zero where not given; any finite value is a start."""
    return _vehicle_table("initial value", initial or {}, INITIAL_NAMES, 0.0, n, None)


def _formulations(formulation, n: int) -> np.ndarray:
    form = np.asarray(formulation)
    if form.ndim == 0:
        form = np.full(n, form)
    if form.shape != (n,) or not np.all(np.isin(form, (1, 2))):
        raise OptionError(f"formulation must be 1 or 2 (or an array of them), got {formulation!r}")
    return np.ascontiguousarray(form, dtype=np.intc)


def _limits(stop_tilt, stop_box) -> np.ndarray:
    """quad_batch_run's limits: tilt [rad] (inf: none), then the box's low and high corners."""
    tilt = math.inf if stop_tilt is None else positive_number("stop_tilt", stop_tilt)
    low, high = np.full(3, -np.inf), np.full(3, np.inf)
    if stop_box is not None:
        box = np.asarray(stop_box, dtype=float)
        if box.shape != (3, 2) or np.isnan(box).any() or np.any(box[:, 0] >= box[:, 1]):
            raise OptionError(f"stop_box = {stop_box!r} must be ((X_min, X_max), (Y_min, "
                              "Y_max), (Z_min, Z_max)) [m] with each min < max")
        low, high = box[:, 0], box[:, 1]
    return np.concatenate([[tilt], low, high])


def _rotor_inputs(rpm, throttle, params):
    """The four inputs of the vehicles' input mode as rows, checked, and the parameters with
    input_mode 2 when they are throttles (the C core reads the same columns either way)."""
    mode = np.asarray((params or {}).get("input_mode", 2 if throttle is not None else 1))
    if throttle is not None:
        if rpm is not None:
            raise OptionError("give rotor speeds (rpm) or throttles (throttle), not both")
        if np.any(mode != 2):
            raise OptionError("throttles drive input_mode 2; params set another input_mode")
        rows = _rows("throttle", throttle, 4, error=RpmError)
        _check_range("throttle", "throttle", rows, _table_rows()["throttle1"],
                     error=RpmError)
        return rows, {**(params or {}), "input_mode": 2}
    if rpm is None:
        raise RpmError("no rotor speeds given: pass rpm (or throttle for input_mode 2)")
    if np.any(mode == 2):
        raise OptionError("input_mode = 2 takes throttles: pass throttle=..., not rpm")
    rows = _rows("rpm", rpm, 4, error=RpmError)
    _check_range("rpm", "n", rows, _table_rows()["n1"], error=RpmError)
    return rows, params
