"""Numpy reference of QuadSensors.fmu's error processes (docs/sensors.md).

Independent code for the tests: it follows docs/sensors.md and never calls the compiled
core. It draws from the same generator (xoshiro256** seeded by SplitMix64, Marsaglia's polar
normals), so that its samples can be held against the FMU's one by one; it uses the C
runtime's log and exp (numpy's), which differ from fmu_src/core/quad_math.h's in the last bit at
most, so the two agree to rounding, not bit for bit.

Parameters are a mapping by the FMU's names (fmu_src/QuadSensors/sensors.toml), values in its units.

Symbols: N noise density, K bias instability density, tau correlation time, rate the sample
rate; per sample the white noise has sigma = N sqrt(rate), and the bias moves as
b_k+1 = phi b_k + q w_k with phi = exp(-1/(rate tau)), q = K sqrt(tau/2 (1 - phi^2)) (a
first-order Gauss-Markov process of stationary variance K^2 tau / 2), or for tau = 0 phi = 1,
q = K / sqrt(rate) (a random walk).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

MASK = (1 << 64) - 1
STREAMS = {"accel": 0, "gyro": 1, "baro": 2, "mag": 3, "gps": 4}
RATES = {"accel": "imu_rate", "gyro": "imu_rate", "baro": "baro_rate", "mag": "mag_rate"}

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
ISA = {"p0": 101325.0, "T0": 288.15, "lapse": 0.0065, "h11": 11000.0, "g0": 9.80665,
       "R": 287.05287}
BARO_RANGE_PA = (1000.0, 120000.0)  # MS5611: 10 to 1200 mbar


class Stream:
    """One generator stream: xoshiro256**, its state from SplitMix64 at seed * 256 + stream."""

    def __init__(self, seed: int, stream: int) -> None:
        x = ((seed & 0xFFFFFFFF) << 8) | stream
        self.s = []
        for _ in range(4):
            x = (x + 0x9E3779B97F4A7C15) & MASK
            z = x
            z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
            self.s.append(z ^ (z >> 31))

    @staticmethod
    def _rotl(x: int, k: int) -> int:
        return ((x << k) | (x >> (64 - k))) & MASK

    def next(self) -> int:
        s = self.s
        out = (self._rotl((s[1] * 5) & MASK, 7) * 9) & MASK
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = self._rotl(s[3], 45)
        return out

    def uniform(self) -> float:
        return (self.next() >> 11) * 2.0**-53

    def normals(self, n: int) -> list[float]:
        """n (even) standard normals by Marsaglia's polar method."""
        out = []
        while len(out) < n:
            u = 2.0 * self.uniform() - 1.0
            v = 2.0 * self.uniform() - 1.0
            s = u * u + v * v
            if s >= 1.0 or s == 0.0:
                continue
            f = math.sqrt(-2.0 * math.log(s) / s)
            out += [u * f, v * f]
        return out


def bias_coefficients(walk: float, tau: float, rate: float) -> tuple[float, float]:
    """(phi, q) of the bias b_k+1 = phi b_k + q w_k (module docstring)."""
    if tau > 0:
        phi = math.exp(-1.0 / (rate * tau))
        return phi, walk * math.sqrt(0.5 * tau * (1.0 - phi * phi))
    return 1.0, walk * math.sqrt(1.0 / rate)


@dataclass
class Channel:
    """A sensor channel's coefficients and its per-seed draws."""

    sigma: float
    phi: float
    q: float
    bias_on: np.ndarray  # (3,)
    M: np.ndarray  # (3, 3): (I + misalignment) diag(1 + scale)
    quantum: float
    range: float


def channel(params: Mapping[str, float], name: str) -> tuple[Channel, Stream]:
    """The channel `name` (accel, gyro, mag, baro) and its stream after the per-seed draws:
    turn-on biases, scale factors, misalignments (12 normals; the barometer 2)."""
    stream = Stream(int(params["seed"]), STREAMS[name])
    rate = params[RATES[name]]
    phi, q = bias_coefficients(params[f"{name}_walk"], params[f"{name}_tau"], rate)
    M = np.eye(3)
    if name == "baro":
        n = stream.normals(2)
        bias_on = np.array([params["baro_bias_sigma"] * n[0], 0.0, 0.0])
        quantum, full_scale = params["baro_quantum"], 0.0
    else:
        n = stream.normals(12)
        bias_on = params[f"{name}_bias_sigma"] * np.array(n[0:3])
        scale = params[f"{name}_scale_sigma"] * np.array(n[3:6])
        pairs = [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]
        for (i, j), value in zip(pairs, n[6:12], strict=True):
            M[i, j] = params[f"{name}_misalign_sigma"] * value
        M = M * (1.0 + scale)[None, :]
        quantum, full_scale = params[f"{name}_quantum"], params[f"{name}_range"]
    sigma = params[f"{name}_noise"] * math.sqrt(rate)
    return Channel(sigma, phi, q, bias_on, M, quantum, full_scale), stream


def _quantised(y, quantum):
    return quantum * np.floor(y / quantum + 0.5) if quantum > 0 else y


def _saturated(y, full_scale):
    return np.clip(y, -full_scale, full_scale) if full_scale > 0 else y


def channel_samples(params: Mapping[str, float], name: str, truth) -> np.ndarray:
    """The channel's samples k = 0, 1, ... of the truth rows (n, 3) (the barometer: (n,) of
    pressures), the bias starting at 0."""
    ch, stream = channel(params, name)
    axes = 1 if name == "baro" else 3
    truth = np.asarray(truth, dtype=float).reshape(-1, axes)
    out = np.empty_like(truth)
    bias = np.zeros(axes)
    for k, row in enumerate(truth):
        n = stream.normals(2 * axes)
        if not params["errors"]:
            out[k] = row
            continue
        y = row.copy() if axes == 1 else ch.M @ row
        y = y + ch.bias_on[:axes] + bias + ch.sigma * np.array(n[:axes])
        bias = ch.phi * bias + ch.q * np.array(n[axes:])
        out[k] = _saturated(_quantised(y, ch.quantum), ch.range)
    if name == "baro" and params["errors"]:
        out = np.clip(out, *BARO_RANGE_PA)
    return out if axes == 3 else out[:, 0]


def isa_pressure(h):
    """ISA (ISO 2533) static pressure [Pa] at geopotential height h [m], up to 20 km."""
    h = np.asarray(h, dtype=float)
    n = ISA["g0"] / (ISA["R"] * ISA["lapse"])
    T11 = ISA["T0"] - ISA["lapse"] * ISA["h11"]
    p11 = ISA["p0"] * (T11 / ISA["T0"]) ** n
    low = ISA["p0"] * (1.0 - ISA["lapse"] * np.minimum(h, ISA["h11"]) / ISA["T0"]) ** n
    high = p11 * np.exp(-ISA["g0"] * (h - ISA["h11"]) / (ISA["R"] * T11))
    return np.where(h <= ISA["h11"], low, high)


def earth_field(params: Mapping[str, float]) -> np.ndarray:
    """The Earth's field at home in the E-frame (ENU) [gauss]."""
    F, D, incl = (params["mag_intensity"], math.radians(params["mag_declination"]),
                  math.radians(params["mag_inclination"]))
    H = F * math.cos(incl)
    return np.array([H * math.sin(D), H * math.cos(D), -F * math.sin(incl)])


def _ecef(lat_deg, lon_deg, h):
    e2 = WGS84_F * (2.0 - WGS84_F)
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    N = WGS84_A / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)
    return np.stack([(N + h) * np.cos(lat) * np.cos(lon), (N + h) * np.cos(lat) * np.sin(lon),
                     (N * (1.0 - e2) + h) * np.sin(lat)], axis=-1)


def enu_of_geodetic(params: Mapping[str, float], lat, lon, alt) -> np.ndarray:
    """The E-frame position (ENU at home lat0 lon0 alt0) of geodetic points on WGS-84: the
    forward transform, closed form, against which the FMU's inverse is held."""
    lat0, lon0 = math.radians(params["lat0"]), math.radians(params["lon0"])
    d = _ecef(lat, lon, alt) - _ecef(params["lat0"], params["lon0"], params["alt0"])
    east = np.array([-math.sin(lon0), math.cos(lon0), 0.0])
    north = np.array([-math.sin(lat0) * math.cos(lon0), -math.sin(lat0) * math.sin(lon0),
                      math.cos(lat0)])
    up = np.array([math.cos(lat0) * math.cos(lon0), math.cos(lat0) * math.sin(lon0),
                   math.sin(lat0)])
    return np.stack([d @ east, d @ north, d @ up], axis=-1)


def gps_fixes(params: Mapping[str, float], xi, xi_dot) -> np.ndarray:
    """The fixes k = 0, 1, ... (n, 6: X Y Z Xdot Ydot Zdot) measured of the truth rows, before
    the delay: Gauss-Markov position error (starting stationary) plus white noise."""
    stream = Stream(int(params["seed"]), STREAMS["gps"])
    start = stream.normals(4)
    sig = np.array([params["gps_pos_sigma_h"]] * 2 + [params["gps_pos_sigma_v"]])
    noise = np.array([params["gps_pos_noise_h"]] * 2 + [params["gps_pos_noise_v"]])
    vnoise = np.array([params["gps_vel_noise_h"]] * 2 + [params["gps_vel_noise_v"]])
    tau = params["gps_pos_tau"]
    phi = math.exp(-1.0 / (params["gps_rate"] * tau)) if tau > 0 else 0.0
    q = sig * math.sqrt(1.0 - phi * phi)
    e = sig * np.array(start[:3])
    xi, xi_dot = np.asarray(xi, dtype=float), np.asarray(xi_dot, dtype=float)
    out = np.empty((len(xi), 6))
    for k in range(len(xi)):
        n = np.array(stream.normals(10))
        if not params["errors"]:
            out[k] = np.concatenate([xi[k], xi_dot[k]])
            continue
        out[k, :3] = xi[k] + e + noise * n[3:6]
        out[k, 3:] = xi_dot[k] + vnoise * n[6:9]
        e = phi * e + q * n[0:3]
    return out
