"""What a sweep flies: `SweepSpec`, plain data, checked when it is made."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadfmu.batch import OUTPUT_NAMES, PARAMETER_NAMES, positive_option
from quadfmu.errors import OptionError, RpmError, UnknownNameError
from quadfmu.fmu.simulation import formulation_number
from quadfmu.model import parameters as parameter_sets
from quadfmu.model.paper import CASES
from quadfmu.sweep.rules import Vary, _check_input_name, _number


def _int_option(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise OptionError(f"{name} = {value!r} must be an integer >= {minimum}")
    if value < minimum:
        raise OptionError(f"{name} = {value!r} must be an integer >= {minimum}")
    return int(value)


def _rpm_set(value, where: str) -> tuple[float, float, float, float]:
    if isinstance(value, str):
        parts = [p for p in re.split(r"[,\s]+", value.strip()) if p]
    else:
        try:
            parts = list(value)
        except TypeError:
            raise RpmError(f"{where} = {value!r}: give four rotor speeds n1,n2,n3,n4") from None
    if len(parts) != 4:
        raise RpmError(f"{where} = {value!r}: give four rotor speeds n1,n2,n3,n4, "
                       f"got {len(parts)}")
    speeds = []
    for p in parts:
        try:
            n = float(p)
        except (TypeError, ValueError):
            raise RpmError(f"{where} = {value!r}: {p!r} is not a number") from None
        if not (math.isfinite(n) and 0 <= n <= 1e5):
            raise RpmError(f"{where} = {value!r}: rotor speed {p} must be finite and in "
                           "[0, 1e5] rpm")
        speeds.append(n)
    return tuple(speeds)


def _box(value) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if isinstance(value, str):
        parts = [p for p in re.split(r"[,\s]+", value.strip()) if p]
    elif isinstance(value, int | float | np.floating | np.integer):
        parts = [value]
    else:
        parts = list(value)
    if len(parts) not in (1, 3):
        raise OptionError(f"box = {value!r}: give one half-width or three (hx, hy, hz), m")
    widths = [positive_option(f"box = {value!r}: half-width", p) for p in parts]
    return tuple(widths * 3) if len(widths) == 1 else tuple(widths)


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep flies; see the module docstring for the rules of `vary`. Each field is a
    key of a spec file and a CLI option (--vary, --samples, ..., --set for fixed, --case for
    cases). Plain data: `to_dict`/`from_dict`, `from_file`."""

    vary: tuple[Vary, ...] = ()
    samples: int | None = None  # random draws per input
    grid: int | None = None  # points per range of a grid
    seed: int = 0
    cases: tuple[int, ...] = ()  # Table 1 case numbers; with no rpm either: case 1
    rpm: tuple[tuple[float, float, float, float], ...] = ()  # explicit sets, rpm
    fixed: Mapping[str, float] = field(default_factory=dict)  # inputs fixed for every run
    stop_time: float = 5.0  # s, as simulate and the FMU's default experiment
    step: float = 0.01  # communication step, s: the metrics' time resolution
    internal_step: float = 1e-3  # RK4 sub-step, s
    formulation: int = 1  # 1 body frame (eq. 24), 2 hybrid (eq. 27); "body"/"hybrid" read too
    param_set: str = "paper"  # a set name or the path of a TOML file
    box: tuple[float, float, float] | None = None  # half-widths around the start, m
    trajectories: bool = False
    trajectory_every: int = 1  # keep every this many communication points
    # The outputs the trajectories keep, in order (None: every output); "X,Y,Z" read too.
    record: tuple[str, ...] | None = None

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        vary = self.vary
        if isinstance(vary, str | Vary):
            vary = [vary]
        put("vary", tuple(Vary.parse(v) for v in vary))
        names = [v.name for v in self.vary]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise OptionError(f"vary: {repeated[0]} is varied twice")

        if not isinstance(self.fixed, Mapping):
            raise OptionError(f"fixed = {self.fixed!r} must map input names to values")
        fixed = {}
        for name, value in self.fixed.items():
            _check_input_name(name)
            if name in names:
                raise OptionError(f"fixed: {name} is also varied; keep one of the two")
            if name in PARAMETER_NAMES:
                fixed[name] = parameter_sets.check_parameter_value(name, value)
            else:
                number = _number(str(value), f"fixed {name}")
                fixed[name] = number
        put("fixed", dict(sorted(fixed.items())))

        if self.samples is not None:
            put("samples", _int_option("samples", self.samples, 1))
        if self.grid is not None:
            put("grid", _int_option("grid", self.grid, 2))
        if self.samples is not None and self.grid is not None:
            raise OptionError("give samples (random draws) or grid (a full grid), not both")
        ranged = [v for v in self.vary if v.distribution != "points"]
        if self.samples is None and self.grid is None and ranged:
            raise OptionError(f"vary {str(ranged[0])!r} needs samples (random draws) or grid "
                              "(points per range)")
        if self.grid is not None:
            for v in self.vary:
                if v.distribution == "normal":
                    v.grid(self.grid, 1.0)  # raises, naming the rule
        put("seed", _int_option("seed", self.seed, 0))

        cases = (self.cases,) if isinstance(self.cases, int) else tuple(self.cases)
        for c in cases:
            if isinstance(c, bool) or not isinstance(c, int | np.integer) or c not in CASES:
                raise OptionError(f"case {c!r} is not a Table 1 case; the cases are "
                                  + ", ".join(map(str, CASES)))
        rpm = self.rpm
        if isinstance(rpm, str) or (len(rpm) == 4 and all(
                isinstance(x, int | float) for x in rpm)):
            rpm = [rpm]
        rpm = tuple(_rpm_set(r, "rpm") for r in rpm)
        if not cases and not rpm:
            cases = (1,)
        put("cases", tuple(int(c) for c in cases))
        put("rpm", rpm)

        for name in ("stop_time", "step", "internal_step"):
            put(name, positive_option(name, getattr(self, name)))
        n_steps = round(self.stop_time / self.step)
        if n_steps < 1 or abs(n_steps * self.step - self.stop_time) > 1e-9 * max(
                1.0, self.stop_time):
            raise OptionError(f"stop_time = {self.stop_time:g} s is not a whole number of "
                              f"steps of {self.step:g} s")
        put("formulation", formulation_number(self.formulation))
        if not isinstance(self.param_set, str) or not self.param_set:
            raise OptionError(f"param_set = {self.param_set!r} must be a set name or a path")
        put("box", _box(self.box))
        if not isinstance(self.trajectories, bool):
            raise OptionError(f"trajectories = {self.trajectories!r} must be true or false")
        put("trajectory_every", _int_option("trajectory_every", self.trajectory_every, 1))
        put("record", _record(self.record, self.trajectories))

    # -- sizes

    @property
    def n_steps(self) -> int:
        return round(self.stop_time / self.step)

    @property
    def n_draws(self) -> int:
        if self.samples is not None:
            return self.samples
        # A grid: K points per range, the given values per value list.
        return math.prod(len(v.points) if v.distribution == "points" else self.grid
                         for v in self.vary)

    @property
    def rpm_sets(self) -> list[tuple[int | None, tuple[float, float, float, float]]]:
        """(case number or None, rotor speeds) in run order: the cases, then the rpm sets."""
        return [(c, CASES[c]) for c in self.cases] + [(None, r) for r in self.rpm]

    @property
    def n_runs(self) -> int:
        return self.n_draws * len(self.rpm_sets)

    # -- plain data

    def to_dict(self) -> dict:
        """The spec as JSON- and TOML-ready data; `from_dict` reads it back."""
        return {
            "vary": [str(v) for v in self.vary],
            "samples": self.samples,
            "grid": self.grid,
            "seed": self.seed,
            "cases": list(self.cases),
            "rpm": [list(r) for r in self.rpm],
            "fixed": dict(self.fixed),
            "stop_time": self.stop_time,
            "step": self.step,
            "internal_step": self.internal_step,
            "formulation": self.formulation,
            "param_set": self.param_set,
            "box": None if self.box is None else list(self.box),
            "trajectories": self.trajectories,
            "trajectory_every": self.trajectory_every,
            # Only when given: the identity (and so the resume) of earlier sweeps stays.
            **({} if self.record is None else {"record": list(self.record)}),
        }

    @classmethod
    def from_dict(cls, data: Mapping, *, source: str = "sweep spec") -> SweepSpec:
        if not isinstance(data, Mapping):
            raise OptionError(f"{source}: a sweep spec is a table of keys, got {data!r}")
        for key in data:
            if key not in SPEC_FILE_KEYS:
                raise UnknownNameError(f"key in {source}:", key, SPEC_FILE_KEYS)
        values = {k: v for k, v in data.items() if v is not None}
        return cls(**values)

    @classmethod
    def from_file(cls, path: str | Path) -> SweepSpec:
        """A spec from a TOML or JSON file (a sweep's manifest.json included)."""
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise OptionError(f"sweep spec {path}: cannot read it ({exc.strerror})") from None
        try:
            if path.suffix == ".json":
                data = json.loads(raw)
            else:
                data = tomllib.loads(raw.decode())
        except (ValueError, UnicodeDecodeError) as exc:
            raise OptionError(f"sweep spec {path}: not valid "
                              f"{'JSON' if path.suffix == '.json' else 'TOML'}: {exc}") from None
        if isinstance(data, dict) and "identity" in data and "spec_hash" in data:
            data = data["identity"]["spec"]
        return cls.from_dict(data, source=str(path))

    def replace(self, **changes) -> SweepSpec:
        return dataclasses.replace(self, **changes)


def _record(record, trajectories: bool) -> tuple[str, ...] | None:
    """SweepSpec.record checked: output names, each once, for trajectories that are kept."""
    if record is None:
        return None
    names = record.split(",") if isinstance(record, str) else record
    if not isinstance(names, list | tuple):
        raise OptionError(f"record = {record!r} must be output names, e.g. X,Y,Z")
    names = tuple(str(n).strip() for n in names)
    for name in names:
        if name not in OUTPUT_NAMES:
            raise UnknownNameError("output in record:", name, OUTPUT_NAMES)
    if not names:
        raise OptionError("record names no output")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise OptionError(f"record: {repeated[0]} is named twice")
    if not trajectories:
        raise OptionError("record names the trajectories' outputs: it needs trajectories = "
                          "true (--trajectories)")
    return names


# The keys of a spec file: SweepSpec's fields, one source of truth.
SPEC_FILE_KEYS = tuple(f.name for f in dataclasses.fields(SweepSpec))
