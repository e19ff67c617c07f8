"""The sensors' error models recover their parameters from long records of the C core
(tests/c/sensors_record.c, compiled without FMI): the Allan deviation of a 2-hour static IMU
record (allantools) gives each axis's noise density within 5 % and its bias random-walk
density within 20 %; the GNSS error's correlation time comes back within 10 %; two seeds give
samples correlated below 0.01."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_sensors import defaults

import quadfmu_build

ROOT = Path(__file__).resolve().parents[2]
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-ffp-contract=off",
          "-fPIC", "-shared"]


class Channel(ctypes.Structure):
    _fields_ = [(n, ctypes.c_double) for n in ("noise", "walk", "tau", "bias_sigma",
                                               "scale_sigma", "misalign_sigma", "quantum",
                                               "range")]


class Params(ctypes.Structure):
    """sensors_core.h's SensParams."""

    _fields_ = [("seed", ctypes.c_int), ("errors", ctypes.c_int),
                *[(n, ctypes.c_double) for n in ("imu_rate", "baro_rate", "mag_rate",
                                                 "gps_rate", "gps_latency")],
                *[(n, Channel) for n in ("accel", "gyro", "mag", "baro")],
                *[(n, ctypes.c_double) for n in (
                    "gps_pos_sigma_h", "gps_pos_sigma_v", "gps_pos_tau", "gps_pos_noise_h",
                    "gps_pos_noise_v", "gps_vel_noise_h", "gps_vel_noise_v", "lat0", "lon0",
                    "alt0", "mag_intensity", "mag_declination", "mag_inclination")]]


def params(**overrides) -> Params:
    """The table's defaults as a SensParams, with overrides by the table's names."""
    values = {**defaults(), **overrides}
    par = Params()
    for name, value in values.items():
        channel, _, field = name.partition("_")
        if channel in ("accel", "gyro", "mag", "baro") and hasattr(Channel, field):
            setattr(getattr(par, channel), field, value)
        else:
            setattr(par, name, value)
    return par


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    lib = tmp_path_factory.mktemp("sensors_core") / "libsensorsrecord.so"
    generated = quadfmu_build.write_core_headers(lib.parent, quadfmu_build.load_spec())
    subprocess.run([cc, *CFLAGS, "-I", str(ROOT / "fmu_src/core"), "-I", str(generated),
                    str(ROOT / "fmu_src/core/sensors_core.c"),
                    str(ROOT / "fmu_src/core/quad_model.c"), str(ROOT / "tests/c/sensors_record.c"),
                    "-o", str(lib), "-lm"], check=True, capture_output=True, text=True)
    core = ctypes.CDLL(str(lib))
    core.record_params_size.restype = ctypes.c_size_t
    assert core.record_params_size() == ctypes.sizeof(Params)  # the mirror is the struct
    double_p = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    core.record_imu.argtypes = [ctypes.POINTER(Params), ctypes.c_long, ctypes.c_long, double_p]
    core.record_gps.argtypes = [ctypes.POINTER(Params), ctypes.c_long, double_p]
    return core


def imu_record(core, par, n_bins, every):
    out = np.empty((n_bins, 6))
    core.record_imu(ctypes.byref(par), n_bins, every, out)
    return out


# Only the white noise and the bias's random walk (tau = 0): the turn-on bias, scale factors
# and misalignments are constants, which the Allan deviation does not see but a quantum or a
# range would add to it.
ALLAN = {f"{c}_{k}": 0.0 for c in ("accel", "gyro") for k in ("tau", "quantum", "range",
                                                                 "scale_sigma",
                                                                 "misalign_sigma")}


SLOW_OTHERS = {"imu_rate": 1e-6, "baro_rate": 1e-6, "mag_rate": 1e-6}
IMU_ONLY = {"baro_rate": 1e-6, "mag_rate": 1e-6, "gps_rate": 1e-6}


def noise_and_walk(allantools, t, adev, n_data, rate):
    """N and K of sigma^2(tau) = N^2/tau + K^2 tau/3 (IEEE Std 952: white noise and rate
    random walk), by least squares weighted with each point's confidence: Greenhall's
    equivalent degrees of freedom of the overlapping ADEV for the term that dominates there
    (white: alpha 0, random walk: alpha -2), from the fit before (three passes from a fit
    relative to each point's size). Weighting by the points' own errors instead would favour
    the points that came out low and bias K down by 10-30 %."""
    A = np.stack([1.0 / t, t / 3.0], axis=-1)
    weight = 1.0 / adev**2
    for _ in range(3):
        (n2, k2), *_ = np.linalg.lstsq(A * weight[:, None], adev**2 * weight, rcond=None)
        model = n2 / t + k2 * t / 3.0
        edf = np.array([allantools.edf_greenhall(0 if n2 / ti > k2 * ti / 3.0 else -2, 2,
                                                 round(ti * rate), n_data, overlapping=True)
                        for ti in t])
        weight = np.sqrt(edf / 2.0) / model  # sigma^2's relative spread is sqrt(2/edf)
    return np.sqrt(n2), np.sqrt(k2)


def test_the_allan_deviation_of_two_hours_recovers_noise_and_random_walk(core):
    """Measured over seeds 1-4 and 2026 (30 axis records): N within 0.3 %, K within 13 % of
    the table's (python tests/gnc/test_sensors_statistics.py-style fit; the gyroscope's K is the
    hardest: its random walk rises above the white noise only after 15 s)."""
    allantools = pytest.importorskip("allantools")
    rate, every = 1000.0, 10
    hours = 2.0
    n_bins = round(hours * 3600 * rate / every)
    par = params(seed=2026, **ALLAN, **IMU_ONLY)
    record = imu_record(core, par, n_bins, every)  # 10 ms means: the ADEV from 10 ms up
    table = defaults()
    taus = np.logspace(-2, np.log10(hours * 3600 / 10), 30)
    for axis in range(6):
        name = "accel" if axis < 3 else "gyro"
        t, adev, _, _ = allantools.oadev(record[:, axis], rate=rate / every,
                                         data_type="freq", taus=taus)
        got_N, got_K = noise_and_walk(allantools, t, adev, n_bins, rate / every)
        assert got_N == pytest.approx(table[f"{name}_noise"], rel=0.05), (axis, got_N)
        assert got_K == pytest.approx(table[f"{name}_walk"], rel=0.20), (axis, got_K)


def test_the_gnss_error_comes_back_with_its_correlation_time(core):
    """A million fixes at 10 Hz (28 h, 1700 correlation times) with the white noise off: the
    lag-one autocorrelation phi of the Gauss-Markov error gives tau = -1/(rate ln phi)."""
    n = 1_000_000
    # The other sensors' clocks slowed to nothing: only the fixes cost time.
    par = params(seed=7, gps_pos_noise_h=0.0, gps_pos_noise_v=0.0, **SLOW_OTHERS)
    out = np.empty((n, 3))
    core.record_gps(ctypes.byref(par), n, out)
    tau = defaults()["gps_pos_tau"]
    for axis in range(3):
        e = out[:, axis]
        phi = np.dot(e[1:], e[:-1]) / np.dot(e[:-1], e[:-1])
        got = -1.0 / (par.gps_rate * np.log(phi))
        # 10 %: the estimate's own spread is sqrt(2/1700) ~ 3.4 % (one sigma) per axis.
        assert got == pytest.approx(tau, rel=0.10), (axis, got)
    # Its size: the stationary sigma of the table, to the same spread.
    assert np.std(out[:, 0]) == pytest.approx(par.gps_pos_sigma_h, rel=0.10)


def test_two_seeds_give_samples_correlated_below_one_percent(core):
    """200 000 gyroscope and accelerometer samples of seeds 1 and 2 (white noise and bias):
    their correlation, of the noise after the bias drift is taken out by differencing."""
    a = imu_record(core, params(seed=1, **IMU_ONLY), 200_000, 1)
    b = imu_record(core, params(seed=2, **IMU_ONLY), 200_000, 1)
    for axis in range(6):
        da, db = np.diff(a[:, axis]), np.diff(b[:, axis])
        # 0.01 against a spread of 1/sqrt(2e5) = 0.0022 for independent streams.
        assert abs(np.corrcoef(da, db)[0, 1]) < 0.01
    # The same seed: the same samples (the streams depend on nothing else).
    np.testing.assert_array_equal(imu_record(core, params(seed=1, **IMU_ONLY), 2000, 1),
                                  a[:2000])
