"""The native batch path: many flights at once, no Python call per step.

The batch library (``dist/libquadbatch.so``, built from ``fmu_src/quad_batch.c`` and
``fmu_src/quad_lanes.c`` by ``build_fmu.py``, its parameter layout generated from
``fmu_src/model.toml``) flies vehicles eight at a time in lane blocks
through the FMU's own physics source (``fmu_src/quad_physics.h``) with the FMU's sub-steps, so
for the same inputs its outputs equal the FMU's bit for bit. The lane loops are compiled once per
instruction set; the widest this CPU runs is used unless ``isa`` names another
(``available_isas()``). It is called through ctypes, which releases the GIL, so threads over
disjoint vehicles use every core.

    >>> from quadfmu.batch import run_batch
    >>> r = run_batch(rpm=[[3760, 3759, 3760, 3761]] * 100, stop_time=5.0, step=0.01,
    ...               params={"m": np.linspace(0.95, 1.05, 100)})
    >>> r["phi"].shape      # (vehicles, records)
    (100, 501)

Inputs are checked here, with the ranges of fmu_src/model.toml; the C loop only computes.
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from quadfmu import fmu as fmu_module
from quadfmu.errors import OptionError, ParameterValueError, RpmError, UnknownNameError

# The parameters of a vehicle (every FMU parameter but the settings), in the order of
# quad_batch_run's params rows, and the pose that sets its initial state, in the order of
# its initial rows: both read from fmu_src/model.toml, as quad_parameters.h is generated.
PARAMETER_NAMES = fmu_module.core_parameter_names()
INITIAL_NAMES = fmu_module.pose_names()
# The fields of QuadOutputs (generated from the table's output rows), in order.
OUTPUT_NAMES = fmu_module.output_names()

_double_p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_int_p = np.ctypeslib.ndpointer(dtype=np.intc, flags="C_CONTIGUOUS")
# C's long: 64 bits on Linux and macOS, 32 on Windows, where numpy's default integer (np.int_)
# is 64 bits since numpy 2. The library's long arrays are made of this type.
_C_LONG = np.dtype(ctypes.c_long)
_long_p = np.ctypeslib.ndpointer(dtype=_C_LONG, flags="C_CONTIGUOUS")


class BatchLibraryError(RuntimeError):
    """The batch library is missing, stale beyond rebuilding, or does not match this code."""


def ensure_library(path: Path | str | None = None) -> Path:
    """The batch library: ``path`` as given, else the installed one, else the checkout's,
    rebuilt when it is missing or older than its sources."""
    if path is not None:
        return Path(path)
    return fmu_module.batch_library()


def loaded_library(path: Path | str | None = None):
    """The batch library of ensure_library(path), loaded. The default one is looked up (and
    built if stale) once per process: once loaded, the dynamic loader hands back the same
    code for its path, whatever a rebuild writes there, and the look-up stats every source
    file, a millisecond per run_batch."""
    if path is not None:
        return _load(str(Path(path)))
    return _default_library()


@lru_cache(maxsize=1)
def _default_library():
    return _load(str(ensure_library()))


# Per input row of quad_batch_run: the rotor speeds, then the disturbances (quad_batch.c's
# QUAD_NIN); each disturbance is a 3-vector.
DISTURBANCE_NAMES = ("wind_E", "F_E", "M_B")
N_INPUTS = 4 + 3 * len(DISTURBANCE_NAMES)
# quad_batch_run's `shared` flags (quad_batch.c's QUAD_SHARED_*): one row for every vehicle.
SHARED_PARAMS, SHARED_INITIAL, SHARED_INPUTS = 1, 2, 4
# stop_reason codes (quad_batch.c).
STOP_REASONS = ("none", "not finite", "tilt", "box")


@lru_cache(maxsize=4)
def _load(path: str):
    lib = ctypes.CDLL(path)
    lib.quad_batch_layout.restype = ctypes.c_int
    lib.quad_batch_layout.argtypes = [ctypes.POINTER(ctypes.c_int)] * 4
    sizes = [ctypes.c_int() for _ in range(4)]
    lib.quad_batch_layout(*map(ctypes.byref, sizes))
    if [s.value for s in sizes] != [len(PARAMETER_NAMES), len(INITIAL_NAMES),
                                    len(OUTPUT_NAMES), N_INPUTS]:
        raise BatchLibraryError(f"{path} has a different layout than quadfmu.batch: rebuild it")
    lib.quad_batch_isa_count.restype = ctypes.c_int
    lib.quad_batch_isa_name.restype = ctypes.c_char_p
    lib.quad_batch_isa_name.argtypes = [ctypes.c_int]
    lib.quad_batch_isa_supported.restype = ctypes.c_int
    lib.quad_batch_isa_supported.argtypes = [ctypes.c_int]
    lib.quad_batch_keys.restype = None
    lib.quad_batch_keys.argtypes = [ctypes.c_long, _double_p, _int_p, _double_p, ctypes.c_long,
                                    ctypes.c_int, _long_p]
    lib.quad_batch_run.restype = None
    lib.quad_batch_run.argtypes = [
        _long_p, _long_p, ctypes.c_long, ctypes.c_long, ctypes.c_double, ctypes.c_double,
        _double_p, _int_p, _double_p, _double_p, ctypes.c_long, ctypes.c_int, ctypes.c_long,
        _double_p,
        ctypes.c_long, _int_p, ctypes.c_int, ctypes.c_int, ctypes.c_void_p, _double_p,
        _long_p, _int_p, ctypes.c_int,
    ]
    return lib


def available_isas(library: Path | str | None = None) -> list[tuple[str, bool]]:
    """The lane integrators of the batch library, narrowest first: (name, this CPU runs it)."""
    lib = loaded_library(library)
    return [(lib.quad_batch_isa_name(i).decode(), bool(lib.quad_batch_isa_supported(i)))
            for i in range(lib.quad_batch_isa_count())]


def _isa_index(lib, isa: str | None) -> int:
    """The integrator to run: the widest this CPU runs, or the one whose name starts with
    `isa` ("baseline", "avx2", "avx512")."""
    names = [lib.quad_batch_isa_name(i).decode() for i in range(lib.quad_batch_isa_count())]
    runs = [bool(lib.quad_batch_isa_supported(i)) for i in range(len(names))]
    if isa is None:
        return max(i for i, ok in enumerate(runs) if ok)
    for i, name in enumerate(names):
        if name.split()[0] == isa:
            if not runs[i]:
                raise OptionError(f"isa = {isa!r}: this CPU does not run {name}")
            return i
    raise OptionError(f"isa = {isa!r} is not one of this library's: "
                      f"{', '.join(n.split()[0] for n in names)}")


@dataclass(frozen=True)
class BatchResult:
    """Trajectories of a batch: ``result["X"]`` is (vehicles, records)."""

    time: np.ndarray          # (records,) s
    # (vehicles, records, len(recorded)) or None when not recorded; float64 or float32.
    records: np.ndarray | None
    final: np.ndarray         # (vehicles, outputs), after the last step
    failed_step: np.ndarray   # (vehicles,) -1, or the step at which the state overflowed
    parameters: dict[str, np.ndarray]
    # (vehicles,) -1, or the step at which the vehicle stopped (overflow, tilt or box), and
    # why: an index into STOP_REASONS.
    stop_step: np.ndarray
    stop_reason: np.ndarray
    isa: str                  # the lane integrator that ran (available_isas)
    recorded: tuple[str, ...] = OUTPUT_NAMES  # the outputs in records' last axis, in order

    names = OUTPUT_NAMES

    def __getitem__(self, name: str) -> np.ndarray:
        if self.records is None:
            raise OptionError("this batch recorded no trajectories (record_every=0); "
                              "use .final_value(name)")
        _output_index(name)  # an unknown name is named as such
        if name not in self.recorded:
            raise OptionError(f"output {name!r} was not recorded (record = "
                              f"{list(self.recorded)}); use .final_value({name!r})")
        return self.records[:, :, self.recorded.index(name)]

    def final_value(self, name: str) -> np.ndarray:
        return self.final[:, _output_index(name)]

    @property
    def n_vehicles(self) -> int:
        return self.final.shape[0]


def _output_index(name: str) -> int:
    try:
        return OUTPUT_NAMES.index(name)
    except ValueError:
        raise UnknownNameError("output", name, OUTPUT_NAMES) from None


def parameter_defaults(param_set: str = "paper") -> dict[str, float]:
    """Every batch parameter: the set's values over the table's defaults (the extensions
    beyond the paper, which a set may leave out, off)."""
    from quadfmu import parameters as parameter_sets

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


def positive_option(name: str, value) -> float:
    """`value` as a float if it is a positive finite number, else OptionError naming it."""
    if isinstance(value, bool):
        raise OptionError(f"{name} = {value!r} is not a number")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{name} = {value!r} is not a number") from None
    if not (math.isfinite(number) and number > 0):
        raise OptionError(f"{name} = {value!r} must be a positive finite number")
    return number


@dataclass(frozen=True)
class _Timing:
    n_steps: int
    step: float
    internal_step: float
    record_every: int

    @property
    def n_records(self) -> int:
        return self.n_steps // self.record_every + 1 if self.record_every else 0


# The FMUs' cap on RK4 sub-steps per communication step (MAX_SUBSTEPS_PER_DO_STEP in
# fmu_src/fmu_glue.c): beyond it the C core's count no longer means anything (it saturates).
MAX_SUBSTEPS_PER_STEP = 100_000_000


def _timing(stop_time, step, internal_step, record_every) -> _Timing:
    stop_time = positive_option("stop_time", stop_time)
    step = positive_option("step", step)
    internal_step = positive_option("internal_step", internal_step)
    if step / internal_step > MAX_SUBSTEPS_PER_STEP:
        raise OptionError(f"step = {step:g} s would need {step / internal_step:.15g} RK4 "
                          f"sub-steps of internal_step = {internal_step:g} s (at most "
                          f"{MAX_SUBSTEPS_PER_STEP} per step)")
    n_steps = round(stop_time / step)
    if n_steps < 1 or abs(n_steps * step - stop_time) > 1e-9 * max(1.0, stop_time):
        raise OptionError(f"stop_time = {stop_time:g} s is not a whole number of steps "
                          f"of {step:g} s")
    if not isinstance(record_every, (int, np.integer)) or record_every < 0:
        raise OptionError(f"record_every = {record_every!r} must be an integer >= 0")
    return _Timing(n_steps, step, internal_step, int(record_every))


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


def _hold(n_rows: int, timing: _Timing, rpm_interval) -> int:
    """Steps each input row holds."""
    if rpm_interval is None:
        hold = max(1, timing.n_steps // n_rows)
        if hold * n_rows != timing.n_steps and n_rows > 1:
            raise OptionError(f"{n_rows} input rows do not divide {timing.n_steps} steps: "
                              "give rpm_interval")
        return hold
    interval = positive_option("rpm_interval", rpm_interval)
    hold = round(interval / timing.step)
    if hold < 1 or abs(hold * timing.step - interval) > 1e-9 * max(1.0, interval):
        raise OptionError(f"rpm_interval = {interval:g} s is not a whole number of "
                          f"steps of {timing.step:g} s")
    return hold


def _parameter_rows(params, param_set: str, n: int) -> tuple[np.ndarray, dict]:
    """(n or 1, parameters): one row when no parameter differs between vehicles
    (quad_batch_run's `shared`), and name -> the n vehicles' values."""
    rows = _table_rows()
    base = parameter_defaults(param_set)
    params = params or {}
    unknown = set(params) - set(PARAMETER_NAMES)
    if unknown:
        raise UnknownNameError("parameter", sorted(unknown)[0], PARAMETER_NAMES)
    m = n if any(np.ndim(v) > 0 for v in params.values()) else 1
    # The set's values (checked when it was read) in every row, then the columns given.
    par = np.empty((m, len(PARAMETER_NAMES)))
    par[:] = [base[name] for name in PARAMETER_NAMES]
    for j, name in enumerate(PARAMETER_NAMES):
        if name in params:
            column = _per_vehicle(name, params[name], m)
            _check_range("parameter", name, column, rows[name])
            par[:, j] = column
    return par, {name: np.broadcast_to(par[:, j], (n,)) for j, name in enumerate(PARAMETER_NAMES)}


def _initial_rows(initial, n: int) -> np.ndarray:
    """(n or 1, initial values): one row when no value differs between vehicles."""
    initial = initial or {}
    unknown = set(initial) - set(INITIAL_NAMES)
    if unknown:
        raise UnknownNameError("initial value", sorted(unknown)[0], INITIAL_NAMES)
    m = n if any(np.ndim(v) > 0 for v in initial.values()) else 1
    init = np.zeros((m, len(INITIAL_NAMES)))
    for j, name in enumerate(INITIAL_NAMES):
        if name in initial:
            column = _per_vehicle(name, initial[name], m)
            _check_range("initial value", name, column, {})
            init[:, j] = column
    return init


def _formulations(formulation, n: int) -> np.ndarray:
    form = np.asarray(formulation)
    if form.ndim == 0:
        form = np.full(n, form)
    if form.shape != (n,) or not np.all(np.isin(form, (1, 2))):
        raise OptionError(f"formulation must be 1 or 2 (or an array of them), got {formulation!r}")
    return np.ascontiguousarray(form, dtype=np.intc)


def _limits(stop_tilt, stop_box) -> np.ndarray:
    """quad_batch_run's limits: tilt [rad] (inf: none), then the box's low and high corners."""
    tilt = math.inf if stop_tilt is None else positive_option("stop_tilt", stop_tilt)
    low, high = np.full(3, -np.inf), np.full(3, np.inf)
    if stop_box is not None:
        box = np.asarray(stop_box, dtype=float)
        if box.shape != (3, 2) or np.isnan(box).any() or np.any(box[:, 0] >= box[:, 1]):
            raise OptionError(f"stop_box = {stop_box!r} must be ((X_min, X_max), (Y_min, "
                              "Y_max), (Z_min, Z_max)) [m] with each min < max")
        low, high = box[:, 0], box[:, 1]
    return np.concatenate([[tilt], low, high])


@dataclass(frozen=True)
class _Recording:
    """What run_batch records: the outputs (names, and their QuadOutputs indices), the
    element type, and the caller's buffer to record into (or None: a new one)."""

    names: tuple[str, ...]
    indices: np.ndarray  # intc
    dtype: np.dtype
    out: np.ndarray | None
    every: int

    def buffer(self, n: int, n_records: int) -> np.ndarray | None:
        if not self.every:
            return None
        shape = (n, n_records, len(self.names))
        if self.out is None:
            return np.empty(shape, dtype=self.dtype)
        out = self.out
        if not isinstance(out, np.ndarray):
            raise OptionError(f"out must be a numpy array, got {type(out).__name__}")
        if out.shape != shape:
            raise OptionError(f"out has shape {out.shape}; this run records {shape} "
                              "(vehicles, records, outputs recorded)")
        if out.dtype != self.dtype:
            raise OptionError(f"out has dtype {out.dtype}; this run records {self.dtype} "
                              f"(dtype={str(self.dtype)!r})")
        if not out.flags.c_contiguous or not out.flags.writeable or not out.flags.aligned:
            raise OptionError("out must be a C-contiguous, aligned, writeable array "
                              "(np.empty(shape, dtype) is)")
        return out


_RECORD_DTYPES = {"float64": np.dtype(np.float64), "float32": np.dtype(np.float32)}


def _recording(record, record_every: int, dtype, out) -> _Recording:
    """run_batch's record, dtype and out, checked."""
    if record is None:
        names = OUTPUT_NAMES
    else:
        if isinstance(record, str) or not hasattr(record, "__iter__"):
            raise OptionError(f"record = {record!r} must be a list of output names, "
                              "e.g. ['X', 'Y', 'Z']")
        names = tuple(record)
        for name in names:
            if not isinstance(name, str):
                raise OptionError(f"record = {record!r}: {name!r} is not an output name")
            _output_index(name)
        if not names:
            raise OptionError("record = [] names no output: give names, or record_every=0 "
                              "for the final outputs only")
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise OptionError(f"record = {list(names)} names {repeated[0]!r} twice")
    try:
        key = np.dtype(dtype).name
    except TypeError:
        key = None
    if key not in _RECORD_DTYPES:
        raise OptionError(f"dtype = {dtype!r} must be 'float64' or 'float32'")
    if out is not None and not record_every:
        raise OptionError("out is given but record_every=0 records nothing to put in it")
    indices = np.array([OUTPUT_NAMES.index(name) for name in names], dtype=np.intc)
    return _Recording(names, indices, _RECORD_DTYPES[key], out, record_every)


def _fly(lib, isa: int, timing: _Timing, par, form, init, inputs, hold, limits,
         threads, recording: _Recording) -> tuple:
    """Runs the C core over every vehicle: (records, final, stop_step, stop_reason)."""
    n, n_rows = form.shape[0], inputs.shape[1]
    # Arrays of one row hold what every vehicle shares.
    shared = sum(flag for flag, rows in ((SHARED_PARAMS, par), (SHARED_INITIAL, init),
                                         (SHARED_INPUTS, inputs))
                 if rows.shape[0] == 1 < n)
    keys = np.empty(n, dtype=_C_LONG)
    records = recording.buffer(n, timing.n_records)
    final = np.empty((n, len(OUTPUT_NAMES)))
    stop_step = np.empty(n, dtype=_C_LONG)
    stop_reason = np.empty(n, dtype=np.intc)
    rec_ptr = records.ctypes.data if records is not None else None
    float32 = int(recording.dtype == np.float32)

    def work(part: range) -> None:
        """Flies vehicles part.start .. part.stop - 1: each thread its own range, keys and
        order, so that nothing but the arguments' checks is left to one thread."""
        lo, hi = part.start, part.stop
        lib.quad_batch_keys(hi - lo, par if shared & SHARED_PARAMS else par[lo:hi],
                            form[lo:hi], inputs if shared & SHARED_INPUTS else inputs[lo:hi],
                            n_rows, shared, keys[lo:hi])
        # Vehicles of one key fly in the same blocks; stable, so that equal keys keep their
        # order.
        order = np.ascontiguousarray(lo + np.argsort(keys[lo:hi], kind="stable"),
                                     dtype=_C_LONG)
        lib.quad_batch_run(order, keys, len(order), timing.n_steps, timing.step,
                           timing.internal_step, par, form, init, inputs, n_rows, shared, hold,
                           limits, timing.record_every, recording.indices,
                           len(recording.indices), float32, rec_ptr, final, stop_step,
                           stop_reason, isa)

    workers = (os.cpu_count() or 1) if threads == 0 else max(1, int(threads or 1))
    bounds = np.linspace(0, n, min(workers, n) + 1).round().astype(int)
    parts = [range(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
    # The first part on this thread, which would otherwise only wait: one thread fewer to
    # start, and no hand-over at the end.
    failures: list[BaseException] = []

    def guarded(part: range) -> None:
        try:
            work(part)
        except BaseException as exc:  # re-raised on this thread below
            failures.append(exc)

    others = [threading.Thread(target=guarded, args=(part,)) for part in parts[1:]]
    for thread in others:
        thread.start()
    try:
        work(parts[0])
    finally:
        for thread in others:
            thread.join()
    if failures:
        raise failures[0]
    return records, final, stop_step, stop_reason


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


def run_batch(
    *,
    rpm=None,
    throttle=None,
    stop_time: float,
    step: float = 0.01,
    rpm_interval: float | None = None,
    params: Mapping[str, object] | None = None,
    param_set: str = "paper",
    initial: Mapping[str, object] | None = None,
    formulation=1,
    internal_step: float = 1e-3,
    record_every: int = 1,
    record=None,
    dtype="float64",
    out: np.ndarray | None = None,
    wind_E=None,
    F_E=None,
    M_B=None,
    stop_tilt: float | None = None,
    stop_box=None,
    threads: int | None = 1,
    isa: str | None = None,
    library: Path | str | None = None,
) -> BatchResult:
    """Flies N vehicles for stop_time seconds at communication step `step`.

    rpm: (4,) for every vehicle; (N, 4) one constant set per vehicle; or (N, K, 4), row k
        held for `rpm_interval` seconds (a whole number of steps; default: stop_time / K).
    throttle: instead of rpm, the ESC throttles in [0, 1] (input_mode 2, motors and
        battery), in the same shapes; input_mode is then 2 for every vehicle.
    wind_E, F_E, M_B: the disturbance inputs (E-frame wind [m/s], E-frame force [N], B-frame
        torque [N m]) as (3,), (N, 3) or (N, K, 3), rows held as rpm's are; default zero.
    params: parameter name -> scalar or (N,) array, over the `param_set` defaults.
    initial: X Y Z phi theta psi Xdot Ydot Zdot p q r -> scalar or (N,) array.
    formulation: 1 (eq. 24) or 2 (eq. 27), scalar or (N,).
    record_every: record the outputs every this many steps (0: only the final outputs).
    record: the names of the outputs to record (default all of OUTPUT_NAMES), in the order
        of records' last axis; the others are not computed where the record needs none of
        them. ``final`` always holds every output, as float64.
    dtype: "float64" (default) or "float32", the records' element type: each value is the
        float64 one rounded once.
    out: an array of shape (vehicles, records, len(record)) and that dtype, C-contiguous, to
        record into instead of a new one: a caller that reuses it across runs faults no
        fresh pages. The result's records is this array.
    stop_tilt: stop a vehicle at the first step that ends tilted (Z_B from Z_E) beyond this
        many radians; stop_box: ((X_min, X_max), (Y_min, Y_max), (Z_min, Z_max)) [m], stop a
        vehicle at the first step that ends outside. A stopped vehicle's later records
        repeat its last outputs; the others fly on.
    threads: worker threads over vehicles (None or 1: this thread; 0: one per core).
    isa: the lane integrator ("baseline", "avx2", "avx512"; default the widest this CPU runs).
    """
    timing = _timing(stop_time, step, internal_step, record_every)
    recording = _recording(record, timing.record_every, dtype, out)
    rpm_rows, params = _rotor_inputs(rpm, throttle, params)
    disturbances = {}
    for name, value in zip(DISTURBANCE_NAMES, (wind_E, F_E, M_B), strict=True):
        if value is not None:
            disturbances[name] = _rows(name, value, 3)
            _check_range("input", name, disturbances[name], {}, error=OptionError)
    n = _vehicle_count([rpm_rows, *disturbances.values()], params, initial, formulation)
    inputs = _input_rows(rpm_rows, disturbances, n)
    hold = _hold(inputs.shape[1], timing, rpm_interval)
    par, used = _parameter_rows(params, param_set, n)
    init = _initial_rows(initial, n)
    form = _formulations(formulation, n)
    limits = _limits(stop_tilt, stop_box)
    lib = loaded_library(library)
    chosen = _isa_index(lib, isa)

    records, final, stop_step, stop_reason = _fly(lib, chosen, timing, par, form, init,
                                                  inputs, hold, limits, threads, recording)
    failed = np.where(stop_reason == STOP_REASONS.index("not finite"), stop_step, -1)
    time = (np.arange(timing.n_records) * (timing.step * timing.record_every)
            if timing.record_every else np.empty(0))
    return BatchResult(time=time, records=records, final=final, failed_step=failed,
                       parameters=used, stop_step=stop_step, stop_reason=stop_reason,
                       isa=lib.quad_batch_isa_name(chosen).decode(), recorded=recording.names)
