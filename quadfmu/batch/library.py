"""The native batch library: its layout (the parameter, initial-state and output rows of
quad_batch_run, read from the table as the C headers are generated) and loading it through
ctypes, once per process, with the instruction sets it was built for."""

from __future__ import annotations

import contextlib
import ctypes
import signal
import threading
from functools import lru_cache
from pathlib import Path

import numpy as np

from quadfmu import fmu as fmu_module
from quadfmu.errors import BatchLibraryError, OptionError

# The parameters of a vehicle (every FMU parameter but the settings), in the order of
# quad_batch_run's params rows, and the pose that sets its initial state, in the order of
# its initial rows: both read from fmu_src/Quadcopter/model.toml, as quad_parameters.h is generated.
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


@contextlib.contextmanager
def interrupts_after_the_call():
    """Ctrl-C or SIGTERM in a call into the library takes effect when it returns. numpy's
    ndpointer checks the arguments in Python, where the handler's exception would come out
    as ctypes' ArgumentError ("argument 9: KeyboardInterrupt") instead of the interrupt
    (seen stopping a sweep). On this thread's way out the signal goes to the handler it
    was for; off the main thread (which alone runs handlers) nothing changes."""
    interrupts = (signal.SIGINT, signal.SIGTERM)
    if threading.current_thread() is not threading.main_thread() or any(
            signal.getsignal(s) is None for s in interrupts):  # a handler not set from Python
        yield
        return
    caught: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum))
                for s in interrupts}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if caught:
            handler = previous[caught[0]]
            if callable(handler):
                handler(caught[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(caught[0])
