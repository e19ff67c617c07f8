"""ctypes view of the controller core (fmu_src/core/ctrl_core.h), compiled without FMI, for the
tests that hold it against quadfmu.control."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from quadfmu.control import fmu_parameter_defaults
from quadfmu.model.vehicle import vehicle

ROOT = Path(__file__).resolve().parents[2]
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-ffp-contract=off",
          "-fPIC", "-shared"]
STATES = ("X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r")


class Loop(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("kp", "kd", "ki", "integral_limit",
                                               "integral_zone")]


class Params(ctypes.Structure):
    _fields_ = [
        *[(n, ctypes.c_double) for n in ("m", "g", "l", "Ixx", "Iyy", "Izz", "b", "d")],
        ("mode", ctypes.c_int), ("thrust_to_weight", ctypes.c_double),
        ("dev_x", ctypes.c_double * 12), ("dev_u", ctypes.c_double * 4),
        ("horizontal", Loop), ("vertical", Loop), ("attitude", Loop), ("yaw", Loop),
        ("max_tilt", ctypes.c_double), ("cruise_xy", ctypes.c_double),
        ("cruise_z", ctypes.c_double),
    ]


class Memory(ctypes.Structure):
    _fields_ = [("integral", ctypes.c_double * 3), ("t_last", ctypes.c_double),
                ("has_t_last", ctypes.c_int)]


class Gain(ctypes.Structure):
    _fields_ = [("K", (ctypes.c_double * 12) * 4), ("u0", ctypes.c_double * 4),
                ("psi", ctypes.c_double)]


def build(out_dir: Path) -> ctypes.CDLL:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is required to build the FMU and its tests"
    lib = out_dir / "libctrlcore.so"
    subprocess.run([cc, *CFLAGS, "-I", str(ROOT / "fmu_src/core"),
                    str(ROOT / "fmu_src/core/ctrl_core.c"),
                    "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    core = ctypes.CDLL(str(lib))
    core.ctrl_design_lqr.argtypes = [ctypes.POINTER(Params), ctypes.c_double,
                                     ctypes.POINTER(Gain)]
    core.ctrl_evaluate.argtypes = [
        ctypes.POINTER(Params), ctypes.POINTER(Gain), ctypes.POINTER(Memory), ctypes.c_double,
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double),
        ctypes.POINTER(Memory)]
    return core


def params(vehicle_set="paper", mode=1, **overrides) -> Params:
    """The core's parameters: a vehicle set and quadfmu.control's defaults (the FMU's
    parameter names), with overrides by those names."""
    P = vehicle(vehicle_set)
    v = {**fmu_parameter_defaults(), **overrides}
    p = Params(m=P.m, g=P.g, l=P.l, Ixx=P.Ixx, Iyy=P.Iyy, Izz=P.Izz, b=P.b, d=P.d, mode=mode,
               thrust_to_weight=v["thrust_to_weight"], max_tilt=v["max_tilt"],
               cruise_xy=v["lqr_cruise_xy"], cruise_z=v["lqr_cruise_z"])
    p.dev_x[:] = [v[f"lqr_dev_{n}"] for n in STATES]
    p.dev_u[:] = [v[f"lqr_dev_U{k}"] for k in range(1, 5)]
    for field, loop in (("horizontal", "xy"), ("vertical", "z")):
        setattr(p, field, Loop(*(v[f"pid_{loop}_{n}"] for n in
                                 ("kp", "kd", "ki", "integral_limit", "integral_zone"))))
    for field, loop in (("attitude", "att"), ("yaw", "yaw")):
        setattr(p, field, Loop(v[f"pid_{loop}_kp"], v[f"pid_{loop}_kd"], 0.0, 0.0, 0.0))
    return p


def design(core, p: Params, psi: float) -> np.ndarray:
    gain = Gain()
    assert core.ctrl_design_lqr(ctypes.byref(p), psi, ctypes.byref(gain)) == 0
    return gain


def evaluate(core, p: Params, gain: Gain, memory: Memory, t: float, x, ref):
    """(n1..n4, U asked, saturated, the memory after this evaluation)."""
    xs = (ctypes.c_double * 12)(*x)
    rs = (ctypes.c_double * 4)(*ref)
    n, U, nxt = (ctypes.c_double * 4)(), (ctypes.c_double * 4)(), Memory()
    sat = core.ctrl_evaluate(ctypes.byref(p), ctypes.byref(gain), ctypes.byref(memory), t, xs,
                             rs, n, U, ctypes.byref(nxt))
    return np.array(n[:]), np.array(U[:]), sat, nxt
