"""The SITL frame of the batch library (fmu_src/batch/quad_sitl.c) through ctypes: its
functions with their signatures, and the codes its calls return."""

from __future__ import annotations

import ctypes
from functools import lru_cache

_addr, _size = ctypes.c_void_p, ctypes.c_size_t
_int, _double = ctypes.c_int, ctypes.c_double

# quad_sitl_frame's codes below 0 (quad_sitl.c's enum), and what each means.
SHORT, MAGIC, LENGTH, RATE_ZERO, WENT_BACK = -1, -2, -3, -4, -5
FAILED_CALL = {-6: "SetReal", -7: "DoStep", -8: "GetReal"}
NOT_FINITE, NO_MEMORY, TIMEOUT, SOCKET, NO_LOOP = -9, -10, -11, -12, -13
MALFORMED = (SHORT, MAGIC, LENGTH, RATE_ZERO)
# quad_sitl.c's counts, in order.
COUNTS = ("frames", "repeated", "resets", "dropped")

_SIGNATURES = {
    "quad_sitl_new": (_addr, [_addr, _int, _addr, _addr, _addr, _addr, _addr, _size, _addr,
                              _addr, _addr]),
    "quad_sitl_serve": (None, [_addr, _addr, _addr, _addr, _double, _double, _double, _int,
                               _int, _addr, _size]),
    "quad_sitl_free": (None, [_addr]),
    "quad_sitl_read": (_int, [_addr]),
    "quad_sitl_step": (_int, [_addr, _double]),
    "quad_sitl_record": (_int, [_addr]),
    "quad_sitl_rows": (_addr, [_addr, ctypes.POINTER(_size)]),
    "quad_sitl_restart": (None, [_addr]),
    "quad_sitl_log": (_int, [_addr, ctypes.c_char_p]),
    "quad_sitl_frame": (_int, [_addr, _addr, _size]),
    "quad_sitl_reply": (_addr, [_addr]),
    "quad_sitl_loop": (_int, [_addr, _int, _addr, _size, _addr]),
    "quad_sitl_send": (_int, [_addr, _int, _int]),
}


@lru_cache(maxsize=1)
def library():
    """The batch library (built first when stale) with the SITL frame's signatures set."""
    from quadfmu.batch.library import loaded_library

    lib = loaded_library()
    for name, (restype, argtypes) in _SIGNATURES.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = restype, argtypes
    return lib
