"""`simulate`: run the Quadcopter FMU through fmpy and return a `Result`.

It reads like its steps: check every option against the FMU's variable table (so a typo
fails at once, before anything is built or loaded), make sure the FMU is built and current,
instantiate it with its logger on, run it, and free it. Constant speeds, per-step arrays
and held tables run in a tight loop of ours over the fmi2 functions fmpy loaded (no Python
work per step beyond the ctypes calls fmi2SetReal, for speeds that change, fmi2DoStep and
fmi2GetReal, so fmpy's per-call cost is the floor; their FMI 3.0 counterparts for an FMI 3.0
FMU); linearly interpolated tables and files run in fmpy's own loop (`fmpy.simulate_fmu`),
which interpolates them as `fmpy simulate --input-file` does; a callable is called once per
communication step in a loop of ours over `FMU2Slave` (or `FMU3Slave`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadfmu.checks import finite_number, positive_number
from quadfmu.errors import OptionError, ParameterValueError, UnknownNameError
from quadfmu.fmu import ensure_fmu, inputs
from quadfmu.fmu.instance import (
    _all_outputs,
    _initial_names,
    _Instance,
    _load_model,
    _run_controller,
    _run_fmpy,
    _run_steps,
)
from quadfmu.fmu.result import Result
from quadfmu.model import parameters as parameter_sets
from quadfmu.model.vehicle import FORMULATIONS

# More communication points than this is almost certainly a mistake (a step in µs over
# minutes) and would fill memory; say so instead.
MAX_POINTS = 10_000_000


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
        values[key] = finite_number(f"initial {key}", value, error=ParameterValueError)
    return values, name
