"""An FMU instance through fmpy, for quadfmu.simulate and quadfmu.stepper: the FMU loaded
once per process, instantiated, initialised, and run by fmpy's own loop, by the raw step
loop over the binary's exports, or with a controller in the loop."""

from __future__ import annotations

import atexit
import math
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import ClassVar

import numpy as np

from quadfmu.errors import FMUError
from quadfmu.fmu import inputs, variable_table
from quadfmu.fmu.result import FMUIdentity

# The FMU's log categories that report refusals; logCalls (every call) stays off.
_QUIET_CATEGORIES = ["logCalls"]

# ---- the FMU's variables, from the table -----------------------------------------------


@lru_cache(maxsize=1)
def _variables() -> dict[str, dict]:
    return {v["name"]: v for v in variable_table()["variable"]}


@lru_cache(maxsize=1)
def _initial_names() -> tuple[str, ...]:
    return tuple(name for name, v in _variables().items()
                 if v["causality"] == "output" and v.get("initial") == "exact")


@lru_cache(maxsize=1)
def _all_outputs() -> tuple[str, ...]:
    return tuple(name for name, v in _variables().items() if v["causality"] == "output")


# ---- the FMU, loaded once per process ---------------------------------------------------


@dataclass(frozen=True)
class _Model:
    path: Path
    unzipdir: str
    description: object  # fmpy.model_description.ModelDescription
    identity: FMUIdentity
    units: dict[str, str]
    value_references: dict[str, int]
    types: dict[str, str]

    def default_parameters(self) -> dict[str, float]:
        out = {}
        for v in self.description.modelVariables:
            if v.causality == "parameter":
                out[v.name] = int(v.start) if v.type in ("Integer", "Int32") else float(v.start)
        return out


_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer"}


def _load_model(path: Path) -> _Model:
    path = Path(path).resolve()
    stat = path.stat()
    return _load_model_cached(str(path), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=4)
def _load_model_cached(path: str, mtime_ns: int, size: int) -> _Model:
    from fmpy import extract, read_model_description

    description = read_model_description(path, validate=False)
    unzipdir = extract(path)
    atexit.register(shutil.rmtree, unzipdir, ignore_errors=True)
    variables = description.modelVariables
    return _Model(
        path=Path(path),
        unzipdir=unzipdir,
        description=description,
        identity=FMUIdentity(
            guid=description.guid,
            path=path,
            model_name=description.modelName,
            fmi_version=description.fmiVersion,
            generation_tool=description.generationTool or "",
        ),
        units={v.name: v.unit or "" for v in variables},
        value_references={v.name: v.valueReference for v in variables},
        # FMI 3.0's Float64 and Int32 under FMI 2.0's names: one vocabulary for both FMUs.
        types={v.name: _FMI3_TYPES.get(v.type, v.type) for v in variables},
    )


class _Instance:
    """One FMU instance with its logger on, freed on exit; FMI call failures become
    FMUError carrying the FMU's own messages.

    fmpy formats log messages in one native proxy per process, which calls the logger of
    the instance created last, whichever instance logged. So the logger is one function
    for every instance, handing each message to every instance still open (one, unless a
    Stepper lives beside a simulate), and the callbacks of the latest instance are kept
    alive for as long as the proxy may call them."""

    _open: ClassVar[list[_Instance]] = []
    _latest_callbacks = None

    def __init__(self, model: _Model):
        self.model = model
        self.messages: list[str] = []
        self.fmu = None

    @staticmethod
    def _logger(*args):
        # FMI 2.0's logger: (env, instance name, status, category, message); FMI 3.0's:
        # (env, status, category, message).
        status, message = args[-3], args[-1]
        if status >= 1:  # fmi2Warning and worse; logCalls is switched off anyway
            for instance in _Instance._open:
                instance.messages.append(message.decode("utf-8", "replace"))

    def __enter__(self) -> _Instance:
        from fmpy.simulation import instantiate_fmu

        _Instance._open.append(self)
        try:
            self.fmu = instantiate_fmu(self.model.unzipdir, self.model.description,
                                       "CoSimulation", debug_logging=True,
                                       logger=_Instance._logger)
            _Instance._latest_callbacks = self.fmu.callbacks
            self.fmu.setDebugLogging(False, _QUIET_CATEGORIES)
        except Exception as exc:
            _Instance._open.remove(self)
            raise FMUError("fmi2Instantiate", self.messages or [str(exc)]) from None
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        from fmpy.fmi1 import FMICallException

        if self.fmu is not None:
            self.fmu.freeInstance()
            self.fmu = None
            _Instance._open.remove(self)
        if isinstance(exc, FMICallException):
            raise FMUError(exc.function, self.messages or [str(exc)]) from None


# ---- running ----------------------------------------------------------------------------


def _run_fmpy(instance: _Instance, start_values: dict, schedule, grid, stop_time, step,
              recorded, names=inputs.INPUT_NAMES) -> tuple[np.ndarray, np.ndarray]:
    from fmpy import simulate_fmu

    start = dict(start_values)
    signal = None
    if isinstance(schedule, inputs.Constant):
        start.update(zip(names, schedule.rpm, strict=True))
    else:
        signal = schedule.signal(grid)
        if names != inputs.INPUT_NAMES:
            signal.dtype.names = ("time", *names)
        signal = _with_undriven_inputs(signal, instance.model.description, start)
    try:
        result = simulate_fmu(
            instance.model.unzipdir,
            validate=True,  # with a model description given, this only checks start values
            start_time=0.0,
            stop_time=stop_time,
            output_interval=step,
            start_values=start,
            input=signal,
            output=list(recorded),
            model_description=instance.model.description,
            fmu_instance=instance.fmu,
        )
    except Exception as exc:
        from fmpy.fmi1 import FMICallException

        if isinstance(exc, FMICallException):
            raise
        raise FMUError("fmpy.simulate_fmu", [*instance.messages, str(exc)]) from None
    table = np.column_stack([np.asarray(result[name], dtype=float) for name in recorded])
    return np.asarray(result["time"], dtype=float), table


def _with_undriven_inputs(signal: np.ndarray, description, start: Mapping[str, float]
                          ) -> np.ndarray:
    """signal with a constant column for every Real input it does not drive, at the value
    that input starts with. It stays there either way; but fmpy prints `Warning: missing
    input for variable ...` for each input a signal lacks, which the user never gave."""
    undriven = [v for v in description.modelVariables
                if v.causality == "input" and v.type in ("Real", "Float64")
                and v.name not in signal.dtype.names]
    if not undriven:
        return signal
    out = np.empty(signal.shape, dtype=[*signal.dtype.descr,
                                        *((v.name, "<f8") for v in undriven)])
    for name in signal.dtype.names:
        out[name] = signal[name]
    for v in undriven:
        out[v.name] = float(start.get(v.name, v.start if v.start is not None else 0.0))
    return out


def _initialize(instance: _Instance, start_values: dict, *, start_time: float,
                stop_time: float | None = None) -> None:
    """Set-up, start values, initialisation: the FMU ready at start_time (no stop time
    for a Stepper, whose caller decides when to stop)."""
    fmu, model = instance.fmu, instance.model
    vr = model.value_references
    reals = {k: v for k, v in start_values.items() if model.types[k] == "Real"}
    integers = {k: v for k, v in start_values.items() if model.types[k] == "Integer"}
    if _is_fmi3(instance):
        if reals:
            fmu.setFloat64([vr[k] for k in reals], [float(v) for v in reals.values()])
        if integers:
            fmu.setInt32([vr[k] for k in integers], [int(v) for v in integers.values()])
        fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        fmu.exitInitializationMode()
        return
    fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
    if reals:
        fmu.setReal([vr[k] for k in reals], list(reals.values()))
    if integers:
        fmu.setInteger([vr[k] for k in integers], [int(v) for v in integers.values()])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()


def _is_fmi3(instance: _Instance) -> bool:
    return instance.model.identity.fmi_version.startswith("3.")


def _step_sizes(grid, step) -> list[float]:
    """The doStep sizes for `grid`: exactly `step` each (so that every path steps as the
    batch library does), but for a shorter last step to a stop time off the grid."""
    times = grid.tolist()
    sizes = [step] * (len(times) - 1)
    if sizes and not math.isclose(times[-1] - times[-2], step, rel_tol=inputs.TIME_RTOL):
        sizes[-1] = times[-1] - times[-2]
    return sizes


def _raw_functions(fmu, fmi3: bool = False):
    """doStep, getReal and setReal of the loaded binary as fresh ctypes objects taking plain
    addresses (fmpy's own objects stay untouched): the per-step cost is then one foreign call
    each, with no argument conversion. With FMI 3.0, fmi3DoStep, fmi3GetFloat64 and
    fmi3SetFloat64 behind the same signatures as FMI 2.0's."""
    import ctypes

    addr, size = ctypes.c_void_p, ctypes.c_size_t
    if fmi3:
        signatures = {
            "fmi3DoStep": [addr, ctypes.c_double, ctypes.c_double, ctypes.c_bool, addr, addr,
                           addr, addr],
            "fmi3GetFloat64": [addr, addr, size, addr, size],
            "fmi3SetFloat64": [addr, addr, size, addr, size],
        }
    else:
        signatures = {
            "fmi2DoStep": [addr, ctypes.c_double, ctypes.c_double, ctypes.c_int],
            "fmi2GetReal": [addr, addr, size, addr],
            "fmi2SetReal": [addr, addr, size, addr],
        }
    out = []
    for name, argtypes in signatures.items():
        function = fmu.dll[name]
        function.argtypes = argtypes
        function.restype = ctypes.c_int
        out.append(function)
    if not fmi3:
        return out
    do_step3, get3, set3 = out
    flags = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double()
    pointers = [ctypes.addressof(f) for f in flags] + [ctypes.addressof(last)]

    def do_step(c, t, h, no_set_prior):
        return do_step3(c, t, h, bool(no_set_prior), *pointers)

    def get_real(c, refs, n, values):
        return get3(c, refs, n, values, n)

    def set_real(c, refs, n, values):
        return set3(c, refs, n, values, n)

    return [do_step, get_real, set_real]


def _run_steps(instance: _Instance, start_values: dict, schedule, grid, step,
               recorded, names=inputs.INPUT_NAMES) -> tuple[np.ndarray, np.ndarray]:
    """Steps the FMU through `grid` with rotor speeds held over each step: constant, one
    row per step, or a held table. Every step but a shorter last one is exactly `step`
    long and starts at grid[k] = k*step, so the run equals the batch path bit for bit.
    Rows follow fmpy's convention (see _run_controller)."""
    fmu = instance.fmu
    vr = instance.model.value_references
    start = dict(start_values)
    if isinstance(schedule, inputs.Constant):
        start.update(zip(names, schedule.rpm, strict=True))
        rows = None
    elif isinstance(schedule, inputs.PerStep):
        rows = np.ascontiguousarray(schedule.rpm, dtype=np.float64)
        # The first row is the inputs' start value, as the batch path starts from it: the
        # rotors of a lag or of motors start settled at it.
        start.update(zip(names, rows[0], strict=True))
    else:
        signal = schedule.signal(grid)
        rows = np.ascontiguousarray(
            np.column_stack([signal[n] for n in inputs.INPUT_NAMES]), dtype=np.float64)
        start.update(zip(names, rows[0], strict=True))
    _initialize(instance, start, start_time=float(grid[0]), stop_time=float(grid[-1]))

    do_step, get_real, set_real = _raw_functions(fmu, _is_fmi3(instance))
    c = fmu.component
    refs = np.array([vr[n] for n in recorded], dtype=np.uint32)
    input_refs = np.array([vr[n] for n in names], dtype=np.uint32)
    table = np.empty((len(grid), len(recorded)))
    base, stride, n = table.ctypes.data, table.strides[0], len(recorded)

    def check(status: int, function: str) -> None:
        if status > 1:  # fmi2Discard or worse
            raise FMUError(function, instance.messages)

    last = len(grid) - 1
    refs_at, inputs_at = refs.ctypes.data, input_refs.ctypes.data
    # Row k of the speeds, like row k of the table, is at its array's address plus k strides.
    rows_at, rows_stride = (rows.ctypes.data, rows.strides[0]) if rows is not None else (0, 0)
    if rows is not None:
        check(set_real(c, inputs_at, 4, rows_at), "fmi2SetReal")
    check(get_real(c, refs_at, n, base), "fmi2GetReal")
    times, sizes = grid.tolist(), _step_sizes(grid, step)
    for k in range(last):
        if rows is not None and k > 0 and set_real(c, inputs_at, 4, rows_at + rows_stride * k) > 1:
            check(2, "fmi2SetReal")
        if do_step(c, times[k], sizes[k], 1) > 1:
            check(2, "fmi2DoStep")
        if get_real(c, refs_at, n, base + stride * (k + 1)) > 1:
            check(2, "fmi2GetReal")
    fmu.terminate()
    return grid.copy(), table


def _run_controller(instance: _Instance, start_values: dict, function: Callable, grid,
                    step, recorded, names=inputs.INPUT_NAMES,
                    every: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Steps the FMU from communication point to communication point, asking `function`
    for the rotor speeds at every `every`-th (its answer held in between). The rows follow
    fmpy's convention: the row at t_k holds the outputs reached at t_k and the speeds
    applied over the step that ended there (at t_0, the speeds applied over the first
    step)."""
    import ctypes

    fmu = instance.fmu
    vr = instance.model.value_references

    outputs = _all_outputs()
    read_names = (*names, *outputs)
    position = {name: i for i, name in enumerate(read_names)}
    columns = [position[name] for name in recorded]
    read_refs = (ctypes.c_uint * len(read_names))(*(vr[n] for n in read_names))
    read_values = (ctypes.c_double * len(read_names))()
    input_refs = (ctypes.c_uint * 4)(*(vr[n] for n in names))
    input_values = (ctypes.c_double * 4)()
    # The callable's four values set n1..n4, or throttle1..4 in input_mode 2.
    rename = dict(zip(inputs.INPUT_NAMES, names, strict=True))

    _, get_real, set_real = _raw_functions(fmu, _is_fmi3(instance))

    def read() -> list[float]:
        get_real(fmu.component, read_refs, len(read_names), read_values)
        return list(read_values)

    def apply(t: float, row: list[float]) -> None:
        values = inputs.controller_inputs(
            function(t, dict(zip(outputs, row[4:], strict=True))), t)
        if len(values) == 4:
            input_values[:] = [values[n] for n in inputs.INPUT_NAMES]
            set_real(fmu.component, input_refs, 4, input_values)
        else:  # rotor speeds and disturbances
            refs = [vr[rename.get(n, n)] for n in values]
            if _is_fmi3(instance):
                fmu.setFloat64(refs, [float(v) for v in values.values()])
            else:
                fmu.setReal(refs, list(values.values()))

    _initialize(instance, start_values, start_time=float(grid[0]),
                stop_time=float(grid[-1]))

    rows = np.empty((len(grid), len(recorded)))
    apply(float(grid[0]), read())
    rows[0] = [read()[c] for c in columns]
    sizes = _step_sizes(grid, step)
    for k in range(1, len(grid)):
        fmu.doStep(currentCommunicationPoint=float(grid[k - 1]),
                   communicationStepSize=sizes[k - 1])
        row = read()
        rows[k] = [row[c] for c in columns]
        if k < len(grid) - 1 and k % every == 0:
            apply(float(grid[k]), row)
    fmu.terminate()
    return grid.copy(), rows
