"""A synthetic flight and its sensors, written here for the estimator core's tests so that they
need neither the plant nor QuadSensors.fmu: a smooth take-off and wander whose attitude is a
quadcopter's (thrust along Z_B, so the specific force is too), and sensors with exactly the
error processes the filter assumes (white noise, bias random walk, turn-on bias, GNSS
Gauss-Markov error, latency, sample-and-hold). The filter's consistency is then a property of
the filter alone; against QuadSensors.fmu's richer errors the GNC system tests judge it.

Frames as docs/conventions.md: E-frame ENU, Z_E up; R of eq. (7) takes B to E."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# The Earth field of the tests [gauss]: intensity, inclination (down), declination (east).
FIELD = (0.48438, np.radians(62.603), np.radians(4.942))  # QuadSensors.fmu's default (Zagreb)


def smoothstep(t, T):
    """0 -> 1 over [0, T] with zero first to third derivatives at both ends (septic): the
    attitude, which follows the acceleration, starts and ends at rest."""
    s = np.clip(t / T, 0.0, 1.0)
    return s ** 4 * (35 - 84 * s + 70 * s ** 2 - 20 * s ** 3)


REST = 0.3  # [s] on the ground before the take-off: the alignment's time at rest


def position(t):
    """The flight: take-off to 1 m over 4 s, then a slow wander about (1, 0, 1) [m]."""
    r = smoothstep(t - REST, 4.0)
    return np.stack([r * (1.0 + 0.8 * np.sin(0.4 * t)), r * 0.8 * np.sin(0.3 * t),
                     r * (1.0 + 0.5 * np.sin(0.25 * t))], axis=-1)


def yaw(t):
    return 0.4 * smoothstep(t - REST, 4.0) * np.sin(0.2 * t)


def rotation(acc_E, psi, g):
    """R (B to E) of a vehicle whose thrust gives acc_E at yaw psi: Z_B along acc - g_E."""
    z = acc_E + np.array([0.0, 0.0, g])
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    heading = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=-1)
    y = np.cross(z, heading)
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)  # columns x_B, y_B, z_B


@dataclass
class Truth:
    t: np.ndarray        # (n,) sample times k / rate
    p: np.ndarray        # (n, 3) position [m]
    v: np.ndarray        # (n, 3) velocity [m/s]
    R: np.ndarray        # (n, 3, 3) attitude, B to E
    f_B: np.ndarray      # (n, 3) specific force [m/s2]  # noqa: N815 (the frame suffix)
    omega_B: np.ndarray  # (n, 3) body rates [rad/s]  # noqa: N815 (the frame suffix)
    bg: np.ndarray       # (n, 3) gyro bias [rad/s]
    ba: np.ndarray       # (n, 3) accelerometer bias [m/s2]


@lru_cache(maxsize=4)
def truth(duration: float, rate: float, g: float) -> Truth:
    """The flight sampled at t_k = k / rate; derivatives by central differences over 1e-4 s
    (truncation ~1e-9 of these slow motions, rounding ~1e-8). Cached: the callers only read."""
    t = np.arange(int(round(duration * rate))) / rate
    h = 1e-4
    p = position(t)
    v = (position(t + h) - position(t - h)) / (2 * h)
    a = (position(t + h) - 2 * p + position(t - h)) / h ** 2

    def attitude(tt):
        aa = (position(tt + h) - 2 * position(tt) + position(tt - h)) / h ** 2
        return rotation(aa, yaw(tt), g)

    R = rotation(a, yaw(t), g)
    Rdot = (attitude(t + h) - attitude(t - h)) / (2 * h)
    Omega = np.einsum("nji,njk->nik", R, Rdot)  # R^T R_dot = [omega_B]x
    omega = np.stack([Omega[:, 2, 1], Omega[:, 0, 2], Omega[:, 1, 0]], axis=-1)
    f_B = np.einsum("nji,nj->ni", R, a + np.array([0.0, 0.0, g]))
    zeros = np.zeros_like(p)
    return Truth(t, p, v, R, f_B, omega, zeros, zeros)


def earth_field():
    F, inc, dec = FIELD
    return np.array([F * np.cos(inc) * np.sin(dec), F * np.cos(inc) * np.cos(dec),
                     -F * np.sin(inc)])


def held(t, rate, delay, values_at):
    """A sensor sampled at k / rate (reporting the vehicle's state `delay` earlier), held
    between samples: the index of the latest sample at or before each t, and its values."""
    k = np.floor(t * rate + 1e-9)
    return values_at(np.clip(k / rate - delay, 0.0, None)), k


def sensors(tr: Truth, par: dict, rng: np.random.Generator, *, mag_sigma: float,
            outage: tuple[float, float] | None = None,
            outlier: tuple[float, float] | None = None) -> tuple[np.ndarray, Truth]:
    """The sensor outputs (the core's Inputs rows) for a flight, with the filter's own noise
    model (par: the estimator's parameters by name), and the truth with its biases filled in.
    outage: (start, end) with gps_fix = 0; outlier: (time, size) a fix moved by size along X."""
    n = len(tr.t)
    rate = par["imu_rate"]
    dt = 1.0 / rate

    def walk(turn_on, density):
        return turn_on + np.cumsum(rng.normal(0.0, density * np.sqrt(dt), (n, 3)), axis=0)

    bg = walk(rng.normal(0.0, par["gyro_bias_sigma"], 3), par["gyro_bias_walk"])
    ba = walk(rng.normal(0.0, par["accel_bias_sigma"], 3), par["accel_bias_walk"])
    gyro = tr.omega_B + bg + rng.normal(0.0, par["gyro_noise"] * np.sqrt(rate), (n, 3))
    accel = tr.f_B + ba + rng.normal(0.0, par["accel_noise"] * np.sqrt(rate), (n, 3))

    baro_rate, mag_rate, gps_rate = 50.0, 100.0, 10.0
    k_baro = np.floor(tr.t * baro_rate + 1e-9).astype(int)
    baro_noise = rng.normal(0.0, par["baro_noise"], k_baro[-1] + 1)
    baro = tr.p[(k_baro * rate / baro_rate).round().astype(int), 2] + 100.0 + baro_noise[k_baro]

    k_mag = np.floor(tr.t * mag_rate + 1e-9).astype(int)
    i_mag = (k_mag * rate / mag_rate).round().astype(int)
    mag_noise = rng.normal(0.0, mag_sigma, (k_mag[-1] + 1, 3))
    # The heading's error as the filter models it: the field as if the vehicle were yawed by
    # b_psi more (hard and soft iron seen by a vehicle holding its attitude).
    b_psi = rng.normal(0.0, par["mag_heading_bias_sigma"])
    c, s = np.cos(b_psi), np.sin(b_psi)
    field = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ earth_field()  # Rz(-b)
    mag = np.einsum("nji,j->ni", tr.R[i_mag], field) + mag_noise[k_mag]

    # GNSS: the fix at k / gps_rate is the vehicle's at k / gps_rate - latency.
    k_gps = np.floor(tr.t * gps_rate + 1e-9).astype(int)
    fixes = k_gps[-1] + 1
    i_fix = np.clip((np.arange(fixes) / gps_rate - par["gps_latency"]) * rate, 0, None)
    i_fix = i_fix.round().astype(int)
    tau = par["gps_bias_tau"]
    phi = np.exp(-1.0 / (gps_rate * tau))
    sig = np.array([par["gps_bias_sigma_h"], par["gps_bias_sigma_h"], par["gps_bias_sigma_v"]])
    gm = np.empty((fixes, 3))
    gm[0] = rng.normal(0.0, sig)
    for j in range(1, fixes):
        gm[j] = phi * gm[j - 1] + rng.normal(0.0, sig * np.sqrt(1 - phi ** 2))
    white = np.array([par["gps_pos_noise_h"], par["gps_pos_noise_h"], par["gps_pos_noise_v"]])
    gps_pos = tr.p[i_fix] + gm + rng.normal(0.0, 1.0, (fixes, 3)) * white
    gps_vel = tr.v[i_fix] + rng.normal(0.0, 1.0, (fixes, 3)) * np.array(
        [par["gps_vel_noise_h"], par["gps_vel_noise_h"], par["gps_vel_noise_v"]])
    fix = np.full(fixes, 3.0)
    fix_times = np.arange(fixes) / gps_rate
    if outage is not None:
        fix[(fix_times >= outage[0]) & (fix_times < outage[1])] = 0.0
    if outlier is not None:
        gps_pos[np.argmin(abs(fix_times - outlier[0])), 0] += outlier[1]

    # The vehicle starts where the filter is told it does, to pos_sigma.
    start = rng.normal(0.0, par["pos_sigma"], 3)
    p = tr.p + start
    gps_pos = gps_pos + start
    baro = baro + start[2]
    rows = np.concatenate([accel, gyro, baro[:, None], mag, gps_pos[k_gps], gps_vel[k_gps],
                           fix[k_gps][:, None]], axis=1)
    return rows, Truth(tr.t, p, tr.v, tr.R, tr.f_B, tr.omega_B, bg, ba)


def quat_to_matrix(q):
    """R of eq. (7) from scalar-first quaternions (n, 4)."""
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)


def attitude_error(R_true, R_est):
    """The B-frame rotation dtheta with R_true = R_est exp([dtheta]x), (n, 3) [rad]."""
    E = np.einsum("nji,njk->nik", R_est, R_true)
    angle = np.arccos(np.clip((np.trace(E, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0))
    axis = np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], -1)
    scale = np.where(angle > 1e-12, angle / (2 * np.sin(np.maximum(angle, 1e-12))), 0.5)
    return axis * scale[:, None]


def yaw_of(R):
    return np.arctan2(R[:, 1, 0], R[:, 0, 0])


def errors(states, tr: Truth, every: int):
    """The 15 vehicle error components (position, velocity, attitude, gyro and accelerometer
    biases; truth minus estimate, the filter's error-state convention) at the recorded states,
    and the recorded states' 15 x 15 covariance blocks."""
    idx = np.arange(1, len(states) + 1) * every  # the state after period k is at t_{k}
    idx = np.minimum(idx, len(tr.t) - 1)
    R_est = quat_to_matrix(states["q"])
    e = np.concatenate([tr.p[idx] - states["p"], tr.v[idx] - states["v"],
                        attitude_error(tr.R[idx], R_est), tr.bg[idx - 1] - states["bg"],
                        tr.ba[idx - 1] - states["ba"]], axis=1)
    P = states["P"].reshape(-1, 20, 20)[:, :15, :15]
    return e, P, R_est, idx
