"""`Stepper`: the FMU stepped one communication step at a time by its caller.

`simulate` runs a whole experiment and returns its table; a caller that decides each
step as it goes (the live viewer, an interactive session) holds a Stepper instead::

    from quadfmu.fmu.stepper import Stepper
    with Stepper(step=0.01, parameter_set="paper") as s:
        s.outputs()["Z"]                        # at t_0 = 0
        s.do_step((3760, 3759, 3760, 3761))     # the outputs at t_1 = h
        s.time                                  # k·h, never accumulated

Its options are checked as simulate's are (the same check, before the FMU is loaded), and
it runs the same loaded FMU with the same logger: a refused call raises FMUError with the
FMU's own message.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from pathlib import Path

from quadfmu.errors import FMUError, OptionError
from quadfmu.fmu import ensure_fmu, inputs, instance, simulation
from quadfmu.model import parameters as parameter_sets


class Stepper:
    """One co-simulation instance of the FMU; `do_step(rpm)` advances it by `step`."""

    def __init__(
        self,
        *,
        step: float = 0.01,
        rpm=(0.0, 0.0, 0.0, 0.0),
        throttle=None,
        parameter_set: str | Path | parameter_sets.ParameterSet | None = None,
        parameters: Mapping[str, float] | None = None,
        formulation: str | int | None = None,
        initial: Mapping[str, float] | None = None,
        fmu: str | Path | None = None,
    ) -> None:
        step = simulation._positive_time("step", step)
        plan = simulation.check(
            None if throttle is not None else rpm, throttle=throttle, stop_time=step,
            step=step, parameter_set=parameter_set, parameters=parameters,
            formulation=formulation, initial=initial,
        )
        if not isinstance(plan.schedule, inputs.Constant):
            raise OptionError("a Stepper starts from four constant rotor speeds or throttles")
        self.step = plan.step
        self.k = 0
        # n1..n4, or throttle1..4 with throttle= (input_mode 2, motors and battery).
        self.input_names = plan.input_names
        self._start = {**plan.start_values,
                       **dict(zip(self.input_names, plan.schedule.rpm, strict=True))}
        self.model = instance._load_model(ensure_fmu(fmu))
        self.output_names = simulation.output_names()
        vr = self.model.value_references
        self._input_refs = [vr[n] for n in self.input_names]
        self._output_refs = [vr[n] for n in self.output_names]
        self._instance = instance._Instance(self.model).__enter__()
        self._rpm = tuple(plan.schedule.rpm)
        self._initialize()

    def _initialize(self) -> None:
        instance._initialize(self._instance, self._start, start_time=0.0)
        self.k = 0

    @property
    def parameters(self) -> dict[str, float]:
        """The parameter values the FMU runs with (its defaults, then the set and overrides)."""
        used = self.model.default_parameters()
        used.update({k: v for k, v in self._start.items() if k in used})
        return used

    @property
    def time(self) -> float:
        """t_k = k·h, s."""
        return self.k * self.step

    @property
    def rpm(self) -> tuple[float, ...]:
        """The rotor speeds applied over the last step (the initial ones before it)."""
        return self._rpm

    def outputs(self) -> dict[str, float]:
        """Every output of the FMU at t_k, by name."""
        fmu = self._instance.fmu
        get = fmu.getFloat64 if instance._is_fmi3(self._instance) else fmu.getReal
        values = get(self._output_refs)
        return dict(zip(self.output_names, values, strict=True))

    def do_step(self, rpm) -> dict[str, float]:
        """Holds the rotor speeds rpm (four, rpm; or the four throttles of a Stepper made
        with throttle=) from t_k to t_(k+1), steps, and returns the outputs at t_(k+1)."""
        rpm = tuple(rpm)
        if len(rpm) != 4:
            what = "rotor speeds n1..n4" if self.input_names == inputs.INPUT_NAMES else \
                "throttles throttle1..throttle4"
            raise OptionError(f"do_step takes four {what}, got {len(rpm)}")
        if self.input_names == inputs.INPUT_NAMES:
            rpm = tuple(inputs.check_rpm(n, value, f"at t = {self.time:g} s")
                        for n, value in zip(inputs.INPUT_NAMES, rpm, strict=True))
        else:
            simulation._check_throttles(rpm)
            rpm = tuple(float(value) for value in rpm)
        fmu = self._instance.fmu
        with self._calls():
            (fmu.setFloat64 if instance._is_fmi3(self._instance) else fmu.setReal)(
                self._input_refs, list(rpm))
            fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=self.step)
        self.k += 1
        self._rpm = rpm
        return self.outputs()

    def reset(self) -> None:
        """Back to t = 0 with the start values given at construction."""
        with self._calls():
            self._instance.fmu.reset()
            self._initialize()
        self._rpm = tuple(self._start[n] for n in self.input_names)

    @contextlib.contextmanager
    def _calls(self):
        """FMI call failures as FMUError with the FMU's messages, as simulate reports them."""
        from fmpy.fmi1 import FMICallException

        try:
            yield
        except FMICallException as exc:
            raise FMUError(
                exc.function, self._instance.messages or [str(exc)]) from None

    def close(self) -> None:
        """Frees the instance (idempotent)."""
        if self._instance is not None:
            self._instance.__exit__(None, None, None)
            self._instance = None

    def __enter__(self) -> Stepper:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
