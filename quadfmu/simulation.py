"""`simulate`: run the Quadcopter FMU through fmpy and return a `Result`.

It reads like its steps: check every option against the FMU's variable table (so a typo
fails at once, before anything is built or loaded), make sure the FMU is built and current,
instantiate it with its logger on, run it, and free it. Constant speeds, per-step arrays
and held tables run in a tight loop of ours over the fmi2 functions fmpy loaded (no Python
work per step beyond the ctypes calls fmi2SetReal, for speeds that change, fmi2DoStep and
fmi2GetReal, so fmpy's per-call cost is the floor); linearly
interpolated tables and files run in fmpy's own loop (`fmpy.simulate_fmu`), which
interpolates them as `fmpy simulate --input-file` does; a callable is called once per
communication step in a loop of ours over `FMU2Slave`.
"""

from __future__ import annotations

import atexit
import math
import shutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import ClassVar

import numpy as np

from quadfmu import inputs
from quadfmu import parameters as parameter_sets
from quadfmu.checks import positive_number
from quadfmu.errors import FMUError, OptionError, ParameterValueError, UnknownNameError
from quadfmu.fmu import ensure_fmu, variable_table
from quadfmu.result import FMUIdentity, Result
from quadfmu.vehicle import FORMULATIONS

# More communication points than this is almost certainly a mistake (a step in µs over
# minutes) and would fill memory; say so instead.
MAX_POINTS = 10_000_000

# The FMU's log categories that report refusals; logCalls (every call) stays off.
_QUIET_CATEGORIES = ["logCalls"]


def simulate(
    rpm=None,
    *,
    throttle=None,
    stop_time: float = 5.0,
    step: float | None = None,
    parameter_set: str | Path | parameter_sets.ParameterSet | None = None,
    parameters: Mapping[str, float] | None = None,
    formulation: str | int | None = None,
    initial: Mapping[str, float] | None = None,
    outputs: Iterable[str] | None = None,
    interpolation: str = "linear",
    fmu: str | Path | None = None,
    output_interval: float | None = None,
    step_size: float | None = None,
    start_values: Mapping[str, float] | None = None,
    controller_period: float | None = None,
) -> Result:
    """Simulates the quadcopter from t = 0 to `stop_time` and returns the Result.

    rpm            rotor speeds n1..n4 in rpm: four numbers, a table of rows
                   (t, n1, n2, n3, n4), the path of an fmpy input CSV, a (K, 4) array
                   with one row per step, or a callable f(t, outputs) -> (n1, n2, n3, n4)
                   (see quadfmu.inputs)
    throttle       instead of rpm: the throttles throttle1..throttle4 in [0, 1] of the ESCs
                   (input_mode 2, motors and battery: docs/motors-and-battery.md), in any
                   of the forms rpm takes; input_mode is then set to 2
    stop_time      s, > 0
    step           communication step, s, > 0 (default 0.01); the FMU integrates each
                   step by RK4 in sub-steps no longer than its parameter internal_step
    parameter_set  "paper" (the FMU's defaults), "os4", "crazyflie2", a TOML path, or a
                   ParameterSet; None means the FMU's defaults
    parameters     name -> value overriding the set, e.g. {"m": 1.2, "internal_step": 1e-4}
    formulation    "body" (eq. 24) or "hybrid" (eq. 27), or 1 / 2; None: the FMU's default
    initial        initial pose and velocities by output name (X Y Z [m], phi theta psi
                   [rad], Xdot Ydot Zdot [m/s], p q r [rad/s]); unnamed ones start at 0
    outputs        output names to record (default: all); n1..n4 are always recorded
    interpolation  for tables and files: "linear" (fmpy's reading) or "hold"
    fmu            path of the FMU; default dist/Quadcopter.fmu, rebuilt when stale
    controller_period
                   with a callable: call it only at t = k*controller_period (k counted)
                   and hold its answer in between, as QuadClosedLoop.fmu's controller
                   samples; a whole multiple of step, s. Default: every step

    fmpy's names for the same things are accepted too, so that a call written for
    fmpy.simulate_fmu reads here: output_interval and step_size are step, start_values
    holds parameters and initial values in one mapping.
    """
    plan = check(rpm, throttle=throttle, stop_time=stop_time, step=step,
                 parameter_set=parameter_set,
                 parameters=parameters, formulation=formulation, initial=initial,
                 outputs=outputs, interpolation=interpolation,
                 output_interval=output_interval, step_size=step_size,
                 start_values=start_values, controller_period=controller_period)
    start_values, recorded, schedule = plan.start_values, plan.recorded, plan.schedule
    stop_time, step, grid, names = plan.stop_time, plan.step, plan.grid, plan.input_names

    model = _load_model(ensure_fmu(fmu))
    with _Instance(model) as instance:
        if isinstance(schedule, inputs.Controller):
            time, table = _run_controller(instance, start_values, schedule.function, grid,
                                          step, recorded, names, plan.steps_per_sample)
        elif isinstance(schedule, inputs.Table) and schedule.interpolation == "linear":
            # Linear tables interpolate between communication points exactly as
            # `fmpy simulate --input-file` does: let fmpy's loop do it.
            time, table = _run_fmpy(instance, start_values, schedule, grid, stop_time,
                                    step, recorded, names)
        else:
            time, table = _run_steps(instance, start_values, schedule, grid, step, recorded,
                                     names)

    used = model.default_parameters()
    used.update({k: v for k, v in start_values.items() if k in used})
    return Result(
        time,
        {name: table[:, j] for j, name in enumerate(recorded)},
        units={name: model.units[name] for name in recorded},
        parameters=used,
        parameter_set=plan.parameter_set,
        fmu=model.identity,
        settings={
            "start_time": 0.0,
            "stop_time": stop_time,
            "step": step,
            "formulation": _formulation_name(used["formulation"]),
            "input": _describe(schedule, names),
            "interpolation": interpolation,
            "initial": {k: v for k, v in start_values.items() if k in _initial_names()},
            **({"controller_period": controller_period} if controller_period is not None
               else {}),
        },
    )


# ---- checking the options (before the FMU is touched) ----------------------------------


@dataclass(frozen=True)
class Plan:
    """A run's options, checked: what simulate() hands to the FMU."""

    stop_time: float
    step: float
    start_values: dict  # parameters and initial conditions, name -> value
    parameter_set: str | None
    recorded: tuple[str, ...]  # the inputs (n1..n4 or throttle1..4), then the outputs
    schedule: inputs.Schedule
    grid: np.ndarray  # the communication points, s (inputs.time_grid)
    input_names: tuple[str, ...] = inputs.INPUT_NAMES  # what the schedule's columns set
    steps_per_sample: int = 1  # a callable is called every this many steps


# The inputs of input_mode 2 (motors and battery), in the order of n1..n4.
THROTTLE_NAMES = ("throttle1", "throttle2", "throttle3", "throttle4")


def _describe(schedule, names) -> str:
    text = schedule.describe()
    if names == THROTTLE_NAMES:
        text = text.replace(" rpm", "").replace("speeds", "throttles") + " (throttles)"
    return text


def _check_throttles(throttle) -> None:
    """OptionError naming the first throttle outside [0, 1] of four numbers, a per-step array
    or a table (t, throttle1..4); files and callables are checked by the FMU, which names
    the input it refuses."""
    if callable(throttle) or isinstance(throttle, str | Path):
        return
    if isinstance(throttle, np.ndarray) and throttle.dtype.names is not None:
        return
    try:
        values = np.asarray(throttle, dtype=float)
    except (TypeError, ValueError):
        raise OptionError(f"cannot read throttles from {type(throttle).__name__}: give four "
                          "numbers in [0, 1], a (K, 4) array or a callable") from None
    if values.ndim == 2 and values.shape[-1] == 5:
        values = values[:, 1:]  # a table: times, then the four throttles
    if values.ndim == 0 or values.shape[-1] != 4:
        raise OptionError(f"throttle must have four values per row, got shape {values.shape}")
    bad = ~np.isfinite(values) | (values < 0.0) | (values > 1.0)
    if np.any(bad):
        index = np.unravel_index(int(np.argmax(bad)), values.shape)
        where = f" in row {index[0]}" if values.ndim > 1 else ""
        raise OptionError(f"{THROTTLE_NAMES[index[-1]]} = {float(values[index])!r}{where} "
                          "must be a throttle in [0, 1]")


def check(
    rpm=None,
    *,
    throttle=None,
    stop_time: float = 5.0,
    step: float | None = None,
    parameter_set=None,
    parameters: Mapping[str, float] | None = None,
    formulation: str | int | None = None,
    initial: Mapping[str, float] | None = None,
    outputs: Iterable[str] | None = None,
    interpolation: str = "linear",
    output_interval: float | None = None,
    step_size: float | None = None,
    start_values: Mapping[str, float] | None = None,
    controller_period: float | None = None,
) -> Plan:
    """Checks simulate()'s options against the FMU's variable table without building or
    loading the FMU, and raises the error simulate() would raise."""
    stop_time = _positive_time("stop_time", stop_time)
    step = _communication_step(step=step, output_interval=output_interval,
                               step_size=step_size)
    parameters, initial = _split_start_values(start_values, parameters, initial)
    if step > stop_time * (1 + inputs.TIME_RTOL):
        raise OptionError(f"step = {step:g} s is longer than stop_time = {stop_time:g} s")
    if stop_time / step > MAX_POINTS:
        raise OptionError(
            f"stop_time / step = {stop_time / step:.3g} communication points; more than "
            f"{MAX_POINTS:g} is not supported: use a larger step"
        )
    start_values, set_name = _start_values(parameter_set, parameters, formulation, initial)
    names = inputs.INPUT_NAMES
    if throttle is not None:
        if rpm is not None:
            raise OptionError("give rotor speeds (rpm) or throttles (throttle), not both")
        if start_values.get("input_mode", 2) != 2:
            raise OptionError("throttles drive input_mode 2; parameters set input_mode = "
                              f"{start_values['input_mode']:g}")
        _check_throttles(throttle)
        start_values["input_mode"] = 2
        names, rpm = THROTTLE_NAMES, throttle
    elif start_values.get("input_mode", 1) == 2:
        raise OptionError("input_mode = 2 takes throttles: pass throttle=..., not rpm")
    recorded = (*names, *_output_names(outputs))
    schedule = inputs.schedule(rpm, interpolation=interpolation)
    grid = inputs.time_grid(stop_time, step)
    if isinstance(schedule, inputs.PerStep):
        schedule.check_steps(len(grid) - 1)
    every = _steps_per_sample(controller_period, step, schedule)
    return Plan(stop_time, step, start_values, set_name, recorded, schedule, grid, names, every)


def _steps_per_sample(controller_period, step: float, schedule) -> int:
    """How many communication steps a controller's answer is held for: controller_period
    over step, which must be a whole number."""
    if controller_period is None:
        return 1
    period = _positive_time("controller_period", controller_period)
    if not isinstance(schedule, inputs.Controller):
        raise OptionError("controller_period is for a controller: pass a callable as rpm or "
                          "throttle")
    every = round(period / step)
    if every < 1 or abs(period / step - every) > inputs.TIME_RTOL * every:
        raise OptionError(f"controller_period = {period:g} s must be a whole multiple of the "
                          f"communication step {step:g} s")
    return every


DEFAULT_STEP = 0.01  # s, the FMU's default experiment's step


def _communication_step(**names) -> float:
    """The communication step from whichever of its names were given (quadfmu's step,
    fmpy's output_interval and step_size); they must agree."""
    given = {name: _positive_time(name, value) for name, value in names.items()
             if value is not None}
    if len(set(given.values())) > 1:
        listed = " and ".join(f"{name} = {value:g} s" for name, value in given.items())
        raise OptionError(f"{listed} name the same communication step; give one")
    return next(iter(given.values()), DEFAULT_STEP)


def _split_start_values(start_values, parameters, initial) -> tuple[dict, dict]:
    """fmpy's start_values (one mapping of names to values) as quadfmu's parameters and
    initial values, joined with those given by these names."""
    parameters, initial = dict(parameters or {}), dict(initial or {})
    if start_values is None:
        return parameters, initial
    if not isinstance(start_values, Mapping):
        raise OptionError(f"start_values must map names to values, not {start_values!r}")
    for name, value in start_values.items():
        if name in inputs.INPUT_NAMES:
            raise OptionError(f"start_values: {name} is a rotor speed; give the rotor speeds "
                              "as rpm, simulate's first argument")
        target = initial if name in _initial_names() else parameters
        if name in target:
            raise OptionError(f"{name} given twice: in start_values and in "
                              f"{'initial' if target is initial else 'parameters'}")
        target[name] = value
    return parameters, initial


def _positive_time(name: str, value) -> float:
    return positive_number(name, value, unit="s")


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


def output_names() -> tuple[str, ...]:
    """Every output of the FMU, in its order."""
    return _all_outputs()


def _output_names(outputs: Iterable[str] | None) -> tuple[str, ...]:
    if outputs is None:
        return _all_outputs()
    if isinstance(outputs, str):
        outputs = [outputs]
    chosen = []
    for name in outputs:
        if name in inputs.INPUT_NAMES or name in THROTTLE_NAMES:
            continue  # the inputs are always recorded
        if name not in _all_outputs():
            raise UnknownNameError("output", name, _all_outputs())
        if name not in chosen:
            chosen.append(name)
    # Keep the FMU's order, whatever order they were asked in.
    return tuple(n for n in _all_outputs() if n in chosen)


def formulation_number(formulation) -> int:
    """1 (eq. 24) or 2 (eq. 27) from "body", "hybrid", 1, 2, "1" or "2": the one reading of a
    formulation for simulate, the CLI and sweeps."""
    if isinstance(formulation, str):
        key = formulation.strip().lower()
        if key in FORMULATIONS:
            return FORMULATIONS[key]
        if key in ("1", "2"):
            return int(key)
    elif isinstance(formulation, int | float) and not isinstance(formulation, bool) \
            and formulation in (1, 2):
        return int(formulation)
    raise OptionError(
        f"formulation must be 'body' (1, eq. 24) or 'hybrid' (2, eq. 27), not {formulation!r}"
    )


def _formulation_name(value) -> str:
    return {v: k for k, v in FORMULATIONS.items()}[int(value)]


def _start_values(parameter_set, overrides, formulation, initial) -> tuple[dict, str | None]:
    """Start values for the FMU (parameters, then initial conditions), all checked."""
    values: dict[str, float] = {}
    name = None
    if parameter_set is not None:
        chosen = parameter_sets.load(parameter_set)
        values.update(chosen.values())
        name = chosen.name
    for key, value in (overrides or {}).items():
        values[key] = parameter_sets.check_parameter_value(key, value)
    if formulation is not None:
        if "formulation" in (overrides or {}):
            raise OptionError("formulation given twice: as an option and in parameters")
        values["formulation"] = formulation_number(formulation)
    if "formulation" in values:
        values["formulation"] = int(values["formulation"])
    for key, value in (initial or {}).items():
        if key not in _initial_names():
            raise UnknownNameError("initial condition", key, _initial_names())
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ParameterValueError(f"initial {key} = {value!r} is not a number") from None
        if not math.isfinite(number):
            raise ParameterValueError(f"initial {key} = {number} is not a finite number")
        values[key] = number
    return values, name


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
