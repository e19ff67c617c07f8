"""quadfmu: the '+' quadcopter of Benić, Piljek and Kotarski (2016) as FMI 2.0 and 3.0 FMUs.

    import quadfmu
    result = quadfmu.simulate((3760, 3759, 3760, 3761), stop_time=5.0)   # Table 1, case 2
    result["phi"][-1], result.units["phi"]                               # roll at 5 s, rad

See quadfmu.simulation.simulate for the options and quadfmu.inputs for the forms of
rotor-speed input (constants, tables, fmpy input files, arrays, a callable controller).

The names below are imported when first used (PEP 562), not with the package: the
`quadfmu` command imports this package, and `quadfmu --help` must not wait for scipy,
matplotlib and fmpy, which simulate and linearize bring in.
"""

from __future__ import annotations

import importlib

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

_checkout_viewer.install()  # quadfmu.viewer from a checkout's viewer/ folder (see there)

# name -> (module, its name there), imported on first use.
_LAZY = {
    "FMUBuildError": ("quadfmu.fmu", "FMUBuildError"),
    "build": ("quadfmu.fmu", "build"),
    "ensure_fmu": ("quadfmu.fmu", "ensure_fmu"),
    "linearize": ("quadfmu.linearization", "linearize"),
    "ParameterSet": ("quadfmu.parameters", "ParameterSet"),
    "drag_factor": ("quadfmu.parameters", "drag_factor"),
    "hover_rpm": ("quadfmu.parameters", "hover_rpm"),
    "rotor_coefficients": ("quadfmu.parameters", "rotor_coefficients"),
    "thrust_factor": ("quadfmu.parameters", "thrust_factor"),
    "parameter_sets": ("quadfmu.parameters", "available"),
    "load_parameter_set": ("quadfmu.parameters", "load"),
    "FMUIdentity": ("quadfmu.result", "FMUIdentity"),
    "Result": ("quadfmu.result", "Result"),
    "read_csv": ("quadfmu.result", "read_csv"),
    "simulate": ("quadfmu.simulation", "simulate"),
}

__all__ = [  # noqa: F822 - the lazy names are found by __getattr__
    "FMUBuildError", "FMUError", "FMUIdentity", "InputFileError", "OptionError",
    "ParameterSet", "ParameterSetError", "ParameterValueError", "QuadFMUError", "Result",
    "ResultFileError", "RpmError", "UnknownNameError", "build", "drag_factor", "ensure_fmu",
    "hover_rpm", "linearize", "load_parameter_set", "parameter_sets", "read_csv",
    "rotor_coefficients", "simulate", "thrust_factor",
]


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("quadfmu")
        except PackageNotFoundError:  # pragma: no cover - a source tree, not installed
            value = "unknown"
    elif name in _LAZY:
        module, attribute = _LAZY[name]
        value = getattr(importlib.import_module(module), attribute)
    else:
        # A submodule as an attribute (quadfmu.batch after `import quadfmu`), as before,
        # when the package imported most of them.
        try:
            value = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    globals()[name] = value
    return value


def __dir__():
    return sorted({*globals(), *__all__, "__version__"})
