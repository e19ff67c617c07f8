"""quadfmu: the '+' quadcopter of Benić, Piljek and Kotarski (2016) as FMI 2.0 and 3.0 FMUs.

    import quadfmu
    result = quadfmu.simulate((3760, 3759, 3760, 3761), stop_time=5.0)   # Table 1, case 2
    result["phi"][-1], result.units["phi"]                               # roll at 5 s, rad

See quadfmu.simulation.simulate for the options and quadfmu.inputs for the forms of
rotor-speed input (constants, tables, fmpy input files, arrays, a callable controller).

The package is grouped by concern, imports running only downwards (docs/architecture.md):
errors, files, checks < model < fmu, batch < control < report, sweep, sitl < cli. The
module paths from before the grouping (quadfmu.reference, quadfmu.simulation, ...) still
import: `_MOVED` below hands out the moved module itself under its old name.

The names below are imported when first used (PEP 562), not with the package: the
`quadfmu` command imports this package, and `quadfmu --help` must not wait for scipy,
matplotlib and fmpy, which simulate and linearize bring in.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

from quadfmu import _checkout_viewer
from quadfmu.errors import (
    FMUError,
    InputFileError,
    OptionError,
    ParameterSetError,
    ParameterValueError,
    QuadFMUError,
    ResultFileError,
    RpmError,
    UnknownNameError,
)
from quadfmu_build.lazy import lazy_getattr

_checkout_viewer.install()  # quadfmu.viewer from a checkout's viewer/ folder (see there)

# name -> (module, its name there), imported on first use.
_LAZY = {
    "FMUBuildError": ("quadfmu.fmu", "FMUBuildError"),
    "build": ("quadfmu.fmu", "build"),
    "ensure_fmu": ("quadfmu.fmu", "ensure_fmu"),
    "linearize": ("quadfmu.model.linearization", "linearize"),
    "ParameterSet": ("quadfmu.model.parameters", "ParameterSet"),
    "drag_factor": ("quadfmu.model.parameters", "drag_factor"),
    "hover_rpm": ("quadfmu.model.parameters", "hover_rpm"),
    "rotor_coefficients": ("quadfmu.model.parameters", "rotor_coefficients"),
    "thrust_factor": ("quadfmu.model.parameters", "thrust_factor"),
    "parameter_sets": ("quadfmu.model.parameters", "available"),
    "load_parameter_set": ("quadfmu.model.parameters", "load"),
    "FMUIdentity": ("quadfmu.fmu.result", "FMUIdentity"),
    "Result": ("quadfmu.fmu.result", "Result"),
    "read_csv": ("quadfmu.fmu.result", "read_csv"),
    "simulate": ("quadfmu.fmu.simulation", "simulate"),
}

# The old module paths (those the README, docs/ and examples/ name, and every other flat
# module of before the grouping) -> where each module lives now. One table: a new move adds a
# row here, and tests/project/test_layout.py imports every path the docs name.
_MOVED = {
    "quadfmu.paper": "quadfmu.model.paper",
    "quadfmu.parameters": "quadfmu.model.parameters",
    "quadfmu.reference": "quadfmu.model.reference",
    "quadfmu.linearization": "quadfmu.model.linearization",
    "quadfmu.motors": "quadfmu.model.motors",
    "quadfmu.sensors": "quadfmu.model.sensors",
    "quadfmu.inputs": "quadfmu.fmu.inputs",
    "quadfmu.result": "quadfmu.fmu.result",
    "quadfmu.simulation": "quadfmu.fmu.simulation",
    "quadfmu.stepper": "quadfmu.fmu.stepper",
    "quadfmu.system": "quadfmu.fmu.system",
    "quadfmu.gym": "quadfmu.batch.gym",
    "quadfmu.plots": "quadfmu.report.plots",
    "quadfmu.calibration": "quadfmu.report.calibration",
}


class _MovedModule(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports an old path of `_MOVED` as the module at its new path: the same object, so
    `quadfmu.reference is quadfmu.model.reference`, and `python -m quadfmu.calibration` runs
    the new module's code (runpy asks the loader for it)."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in _MOVED:
            return None
        home = importlib.util.find_spec(_MOVED[fullname])
        return importlib.util.spec_from_loader(fullname, self, origin=home.origin)

    def create_module(self, spec):
        module = importlib.import_module(_MOVED[spec.name])
        spec.loader_state = module.__spec__  # the import system sets the alias's spec on it
        return module

    def exec_module(self, module):
        module.__spec__ = module.__spec__.loader_state  # ... which it trades back here

    def get_code(self, fullname):
        return importlib.util.find_spec(_MOVED[fullname]).loader.get_code(_MOVED[fullname])


if not any(isinstance(finder, _MovedModule) for finder in sys.meta_path):
    sys.meta_path.insert(0, _MovedModule())

__all__ = [  # noqa: F822 - the lazy names are found by __getattr__
    "FMUBuildError", "FMUError", "FMUIdentity", "InputFileError", "OptionError",
    "ParameterSet", "ParameterSetError", "ParameterValueError", "QuadFMUError", "Result",
    "ResultFileError", "RpmError", "UnknownNameError", "build", "drag_factor", "ensure_fmu",
    "hover_rpm", "linearize", "load_parameter_set", "parameter_sets", "read_csv",
    "rotor_coefficients", "simulate", "thrust_factor",
]


_lazy_getattr = lazy_getattr(__name__, _LAZY, globals())


def __getattr__(name: str):
    if name != "__version__":
        return _lazy_getattr(name)
    from importlib.metadata import PackageNotFoundError, version

    try:
        value = version("quadfmu")
    except PackageNotFoundError:  # pragma: no cover - a source tree, not installed
        value = "unknown"
    globals()[name] = value
    return value


def __dir__():
    return sorted({*globals(), *__all__, "__version__"})
