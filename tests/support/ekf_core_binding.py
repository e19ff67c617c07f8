"""ctypes view of the estimator core (fmu_src/core/ekf_core.h), compiled without FMI with
tests/c/ekf_harness.c, which flies a whole record in one call: for the tests that drive the
filter with synthetic sensors (tests/support/ekf_synthetic.py) over many seeds."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

import quadfmu_build

ROOT = Path(__file__).resolve().parents[2]
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-ffp-contract=off",
          "-fPIC", "-shared"]
N = 20          # EKF_N
HISTORY = 256   # EKF_HISTORY

# EkfParams, field by field (ekf_core.h); each is estimator.toml's parameter of that name but
# p0, which is X0, Y0, Z0.
PARAM_FIELDS = ("imu_rate", "g", "gyro_noise", "accel_noise", "gyro_bias_walk",
                "accel_bias_walk", "gyro_bias_sigma", "accel_bias_sigma", "pos_sigma",
                "vel_sigma", "tilt_sigma", "yaw_sigma", "gps_pos_noise_h", "gps_pos_noise_v",
                "gps_vel_noise_h", "gps_vel_noise_v", "gps_bias_sigma_h", "gps_bias_sigma_v",
                "gps_bias_tau",
                "gps_latency", "gps_timeout", "baro_noise", "baro_bias_sigma",
                "baro_bias_walk", "mag_heading_noise", "mag_heading_bias_sigma",
                "mag_heading_bias_walk", "mag_declination", "mag_inclination", "gate_gps",
                "gps_reset_count", "gate_baro", "gate_mag", "align_time")


class Params(ctypes.Structure):
    _fields_ = [*[(n, ctypes.c_double) for n in PARAM_FIELDS], ("p0", ctypes.c_double * 3)]


class Inputs(ctypes.Structure):
    _fields_ = [("accel", ctypes.c_double * 3), ("gyro", ctypes.c_double * 3),
                ("baro_alt", ctypes.c_double), ("mag", ctypes.c_double * 3),
                ("gps_pos", ctypes.c_double * 3), ("gps_vel", ctypes.c_double * 3),
                ("gps_fix", ctypes.c_double)]


INPUT_COLUMNS = 17  # Inputs' doubles, in its order


def _d(name, n=None):
    return (name, ctypes.c_double if n is None else ctypes.c_double * n)


class State(ctypes.Structure):
    _fields_ = [
        _d("t"), _d("p", 3), _d("v", 3), _d("q", 4), _d("bg", 3), _d("ba", 3), _d("bgps", 3),
        _d("bbaro"), _d("bpsi"),
        ("P", ctypes.c_double * (N * N)), ("hist", (ctypes.c_double * 6) * HISTORY),
        _d("hist_head"), _d("hist_count"),
        _d("align_accel", 3), _d("align_gyro", 3), _d("align_mag", 3), _d("align_baro"),
        _d("align_n"), _d("baro_offset"), _d("last_imu", 6), _d("last_baro"), _d("last_mag", 3),
        _d("last_gps", 6), _d("has_last_baro"), _d("has_last_mag"), _d("has_last_gps"),
        _d("t_last_gps"), _d("innov_gps", 6), _d("innov_baro"), _d("innov_heading"),
        _d("nis_gps"), _d("gps_fused"), _d("gps_rejected"), _d("baro_rejected"),
        _d("mag_rejected"), _d("invalid_inputs"), _d("gps_rejected_run"), _d("gps_resets"),
        _d("health"),
    ]


def table_defaults() -> dict[str, float]:
    """estimator.toml's parameter defaults, by name (the FMU's)."""
    spec = quadfmu_build.load_spec(quadfmu_build.ESTIMATOR_TOML)
    return {v["name"]: float(v["start"]) for v in spec["variable"]
            if v["causality"] == "parameter"}


def params(**overrides: float) -> Params:
    """The core's parameters: the table's defaults, with overrides by the FMU's names."""
    values = {**table_defaults(), **overrides}
    p = Params(**{n: values[n] for n in PARAM_FIELDS})
    p.p0[:] = [values["X0"], values["Y0"], values["Z0"]]
    return p


class Core:
    """The compiled core and harness."""

    def __init__(self, out_dir: Path):
        cc = shutil.which("cc") or shutil.which("gcc")
        assert cc, "a C compiler is required to build the FMU and its tests"
        lib = out_dir / "libekfcore.so"
        generated = quadfmu_build.write_core_headers(out_dir, quadfmu_build.load_spec())
        subprocess.run([cc, *CFLAGS, "-I", str(ROOT / "fmu_src" / "core"), "-I", str(generated),
                        str(ROOT / "fmu_src/core/ekf_core.c"), str(ROOT / "tests/c/ekf_harness.c"),
                        "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
        self.lib = ctypes.CDLL(str(lib))
        self.lib.ekf_harness_memory_size.restype = ctypes.c_long
        assert self.lib.ekf_harness_memory_size() == ctypes.sizeof(State), \
            "tests/support/ekf_core_binding.py's State is not ekf_core.h's EkfState"
        self.lib.ekf_harness_run.argtypes = [
            ctypes.POINTER(Params), ctypes.c_double, ctypes.c_long, ctypes.c_double,
            ctypes.c_void_p, ctypes.c_long, ctypes.c_void_p]

    def run(self, par: Params, inputs: np.ndarray, dt: float, every: int,
            t0: float = 0.0) -> np.ndarray:
        """The filter over the rows of ``inputs`` (n x 17, Inputs' order), one per IMU period
        dt; its whole state after every ``every``-th period, as a numpy record array."""
        inputs = np.ascontiguousarray(inputs, dtype=np.float64)
        assert inputs.ndim == 2 and inputs.shape[1] == INPUT_COLUMNS
        n = inputs.shape[0]
        states = (State * (n // every))()
        self.lib.ekf_harness_run(ctypes.byref(par), t0, n, dt,
                                 inputs.ctypes.data_as(ctypes.c_void_p), every,
                                 ctypes.cast(states, ctypes.c_void_p))
        return np.ctypeslib.as_array(states)
