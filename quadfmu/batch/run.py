"""The native batch path: many flights at once, no Python call per step.

The batch library (``dist/libquadbatch.so``, built from ``fmu_src/batch/quad_batch.c`` and
``fmu_src/batch/quad_lanes.c`` by ``build_fmu.py``, its parameter layout generated from
``fmu_src/Quadcopter/model.toml``) flies vehicles eight at a time in lane blocks
through the FMU's own physics source (``fmu_src/core/quad_physics.h``) with the FMU's sub-steps, so
for the same inputs its outputs equal the FMU's bit for bit. The lane loops are compiled once per
instruction set; the widest this CPU runs is used unless ``isa`` names another
(``available_isas()``). It is called through ctypes, which releases the GIL, so threads over
disjoint vehicles use every core.

    >>> from quadfmu.batch import run_batch
    >>> r = run_batch(rpm=[[3760, 3759, 3760, 3761]] * 100, stop_time=5.0, step=0.01,
    ...               params={"m": np.linspace(0.95, 1.05, 100)})
    >>> r["phi"].shape      # (vehicles, records)
    (100, 501)

Inputs are checked here, with the ranges of fmu_src/Quadcopter/model.toml; the C loop only computes.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadfmu.batch.library import (
    _C_LONG,
    DISTURBANCE_NAMES,
    OUTPUT_NAMES,
    SHARED_INITIAL,
    SHARED_INPUTS,
    SHARED_PARAMS,
    STOP_REASONS,
    _isa_index,
    interrupts_after_the_call,
    loaded_library,
)
from quadfmu.batch.rows import (
    _check_range,
    _formulations,
    _initial_rows,
    _input_rows,
    _limits,
    _parameter_rows,
    _rotor_inputs,
    _rows,
    _vehicle_count,
)
from quadfmu.checks import positive_number
from quadfmu.errors import OptionError, UnknownNameError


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
# fmu_src/glue/fmu_glue.c): beyond it the C core's count no longer means anything (it saturates).
MAX_SUBSTEPS_PER_STEP = 100_000_000


def _timing(stop_time, step, internal_step, record_every) -> _Timing:
    stop_time = positive_number("stop_time", stop_time)
    step = positive_number("step", step)
    internal_step = positive_number("internal_step", internal_step)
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


def _hold(n_rows: int, timing: _Timing, rpm_interval) -> int:
    """Steps each input row holds."""
    if rpm_interval is None:
        hold = max(1, timing.n_steps // n_rows)
        if hold * n_rows != timing.n_steps and n_rows > 1:
            raise OptionError(f"{n_rows} input rows do not divide {timing.n_steps} steps: "
                              "give rpm_interval")
        return hold
    interval = positive_number("rpm_interval", rpm_interval)
    hold = round(interval / timing.step)
    if hold < 1 or abs(hold * timing.step - interval) > 1e-9 * max(1.0, interval):
        raise OptionError(f"rpm_interval = {interval:g} s is not a whole number of "
                          f"steps of {timing.step:g} s")
    return hold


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
        with interrupts_after_the_call():
            work(parts[0])
    finally:
        for thread in others:
            thread.join()
    if failures:
        raise failures[0]
    return records, final, stop_step, stop_reason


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
