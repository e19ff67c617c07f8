"""The estimator's core (fmu_src/core/ekf_core.c) alone, compiled without FMI and driven through
tests/c/ekf_harness.c by the synthetic flight and sensors of tests/support/ekf_synthetic.py, whose
error processes are the filter's own model: consistent over 50 seeds, better than the raw
fix, through a GNSS outage, past an outlier, with the latency compensated, and with
non-finite samples rejected and counted. Against QuadSensors.fmu in the closed loop:
tests/gnc/test_gnc_system.py."""

from __future__ import annotations

import numpy as np
import pytest
from ekf_core_binding import Core, params, table_defaults
from ekf_synthetic import FIELD, errors, sensors, truth, yaw_of
from scipy.stats import chi2

DT = 1e-3          # the IMU's period at the table's imu_rate
EVERY = 100        # a recorded state every 0.1 s
SEEDS = 50
NEES_DURATION = 30.0  # [s]: 50 flights of 30 s cost ~8 s of CPU (0.14 s per minute flown)


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    return Core(tmp_path_factory.mktemp("ekf"))


@pytest.fixture(scope="module")
def model():
    """The estimator's table defaults with the test field's declination and inclination; the
    magnetometer's noise as the heading noise the filter assumes."""
    F, inclination, declination = FIELD
    over = {"mag_declination": declination, "mag_inclination": inclination}
    values = {**table_defaults(), **over}
    return values, params(**over), values["mag_heading_noise"] * F * np.cos(inclination)


def fly(core, model, seed, duration=60.0, par=None, **events):
    values, default_par, mag_sigma = model
    tr = truth(duration, values["imu_rate"], values["g"])
    rows, tr = sensors(tr, values, np.random.default_rng(seed), mag_sigma=mag_sigma, **events)
    states = core.run(par or default_par, rows, DT, EVERY)
    e, P, R_est, idx = errors(states, tr, EVERY)
    return rows, tr, states, e, P, R_est, idx


def tilt_deg(tr, R_est, idx):
    """Angle between the true and estimated Z_B (roll and pitch error, not heading) [deg]."""
    cos = np.einsum("ni,ni->n", tr.R[idx][:, :, 2], R_est[:, :, 2])
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def heading_deg(tr, R_est, idx):
    return np.degrees(np.angle(np.exp(1j * (yaw_of(tr.R[idx]) - yaw_of(R_est)))))


def rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis))


@pytest.fixture(scope="module")
def fifty(core, model):
    """50 seeds of a 30 s flight: each one's NEES over time, and its error figures."""
    nees, figures = [], []
    for seed in range(SEEDS):
        rows, tr, states, e, P, R_est, idx = fly(core, model, seed, NEES_DURATION)
        nees.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e))
        raw = np.linalg.norm(rows[idx, 10:13] - tr.p[idx], axis=1)
        figures.append((rms(tilt_deg(tr, R_est, idx)), rms(heading_deg(tr, R_est, idx)),
                        rms(np.linalg.norm(e[:, 0:3], axis=1)), rms(raw)))
    return np.array(nees), np.array(figures)


def test_estimate_is_consistent_over_50_seeds(fifty):
    nees, _ = fifty
    n_runs, dof = nees.shape[0], 15
    # Bar-Shalom's test: the average over the runs of the 15-dof NEES (N times it is chi2 with
    # N * 15 dof for a consistent filter) inside its two-sided 95 % bounds, [13.5, 16.6] for
    # 50 runs; here over the flight's 300 recorded times. Measured: 13.75 (a little
    # conservative: the heading's gain is cut to the heading, docs/estimation.md).
    lo, hi = chi2.ppf([0.025, 0.975], n_runs * dof) / n_runs
    average = nees.mean(axis=0)
    assert lo < average.mean() < hi, (average.mean(), lo, hi)
    # No phase of the flight far outside: within 20 % of the bounds at every time (a filter
    # whose variances were half or twice the errors' would be at 30 or 7.5).
    assert 0.8 * lo < average.min() and average.max() < 1.2 * hi, (average.min(),
                                                                   average.max())


def test_estimate_beats_the_raw_fix_and_holds_attitude_and_heading(fifty):
    _, figures = fifty
    tilt, heading, position, raw = figures.T
    # Every seed: the filter's position error RMS below the fix's own (the fix is 0.1 s late,
    # and the filter averages its white noise away; the Gauss-Markov part it cannot).
    assert np.all(position < raw), np.flatnonzero(position >= raw)
    # Tilt: a quadcopter's specific force stays along Z_B, so a tilt error and the
    # accelerometer's bias across the thrust look alike to every sensor; only the climbs'
    # changes of thrust tell them apart. With the calibrated accelerometer's 0.03 m/s2 bias
    # (0.18 deg per axis of ambiguity) and its walk, the RMS over the seeds is 0.29 deg; the
    # bound is the brief's 0.5 deg.
    assert rms(tilt) < 0.5, rms(tilt)
    # Heading: the magnetometer's 1 deg noise and a 6 deg (sigma) heading error of the hard
    # and soft iron, which only the GNSS accelerations tell apart from the yaw; in 30 s of
    # this gentle flight the median seed gets to 1.8 deg RMS, the RMS over the seeds 2.3 deg
    # (docs/estimation.md).
    assert np.median(heading) < 2.0 and rms(heading) < 2.5, (np.median(heading),
                                                             rms(heading))


def test_gnss_outage_keeps_attitude_and_position_recovers_within_5_s(core, model):
    outage = (20.0, 30.0)
    rows, tr, states, e, P, R_est, idx = fly(core, model, 7, 40.0, outage=outage)
    _, _, clean, e_clean, P_clean, _, _ = fly(core, model, 7, 40.0)
    t = tr.t[idx]
    during = (t >= outage[0]) & (t < outage[1])
    after = t >= outage[1] + 5.0
    assert np.all(states["health"][during & (t > outage[0] + 1.5)] == 2)   # dead reckoning
    assert np.all(states["health"][after] == 1)
    # The attitude holds: the gyro and its bias estimate need no fix for 10 s (tilt within
    # 0.5 deg throughout, twice its usual RMS).
    assert tilt_deg(tr, R_est, idx)[during].max() < 0.5
    # Position drifts away from the uninterrupted flight's during the outage (the velocity
    # error integrates: some 1.2 m in 10 s) and within 5 s of the fix's return its error is
    # back below the raw fix's (the fixes then bound it) and inside the filter's own 3 sigma.
    drift = np.linalg.norm(e[:, 0:3] - e_clean[:, 0:3], axis=1)
    assert drift[during].max() > 0.5, drift[during].max()
    pos = np.linalg.norm(e[:, 0:3], axis=1)
    raw = np.linalg.norm(rows[idx, 10:13] - tr.p[idx], axis=1)
    assert pos[after].max() < rms(raw[after]), (pos[after].max(), rms(raw[after]))
    sigma = np.sqrt(np.einsum("nii->n", P[:, 0:3, 0:3]))
    assert np.all(pos[after] < 3.0 * sigma[after])
    # And the filter knows it: its position variance grew during the outage beyond the
    # uninterrupted flight's and came down after (not all the way: how the first fixes split
    # between the position and the GNSS error state stays uncertain).
    trace = np.einsum("nii->n", P[:, 0:3, 0:3])
    trace_clean = np.einsum("nii->n", P_clean[:, 0:3, 0:3])
    assert trace[during].max() > 1.3 * trace_clean[during].max()
    assert trace[after].max() < 0.5 * trace[during].max()


def test_a_100_m_outlier_fix_is_rejected_and_counted(core, model):
    _, tr, states, e, _, _, idx = fly(core, model, 3, 30.0, outlier=(15.0, 100.0))
    _, _, clean, e_clean, _, _, _ = fly(core, model, 3, 30.0)
    assert states["gps_rejected"][-1] == 1 and clean["gps_rejected"][-1] == 0
    assert states["gps_fused"][-1] == clean["gps_fused"][-1] - 1
    # The estimate never saw it: the flight's error is the clean one's to 0.1 m (one fix of
    # 300 fewer).
    assert np.abs(e[:, 0:3] - e_clean[:, 0:3]).max() < 0.1


def test_gnss_latency_is_compensated(core, model):
    """Error-free GNSS fixes 0.1 s late: with the latency known, the estimate's position error
    stays at centimetres; told there is none, it lags by the vehicle's 0.1 s of travel."""
    values, _, mag_sigma = model
    clean = {**values, "gps_pos_noise_h": 0.0, "gps_pos_noise_v": 0.0, "gps_vel_noise_h": 0.0,
             "gps_vel_noise_v": 0.0,
             "gps_bias_sigma_h": 0.0, "gps_bias_sigma_v": 0.0}
    tr = truth(20.0, values["imu_rate"], values["g"])
    rows, tr = sensors(tr, clean, np.random.default_rng(1), mag_sigma=mag_sigma)
    # The filter told the fixes are good to a centimetre.
    over = {"mag_declination": FIELD[2], "mag_inclination": FIELD[1], "gps_pos_noise_h": 0.01,
            "gps_pos_noise_v": 0.01, "gps_vel_noise_h": 0.01, "gps_vel_noise_v": 0.01,
            "gps_bias_sigma_h": 0.01,
            "gps_bias_sigma_v": 0.01}
    err = {}
    for latency in (0.1, 0.0):
        states = core.run(params(**over, gps_latency=latency), rows, DT, EVERY)
        e, *_ = errors(states, tr, EVERY)
        err[latency] = (rms(np.linalg.norm(e[50:, 0:3], axis=1)),   # after 5 s
                        rms(np.linalg.norm(e[50:, 3:6], axis=1)))
    # The vehicle moves at up to ~0.5 m/s and accelerates at ~0.3 m/s2: a 0.1 s lag is
    # centimetres of position and ~3 cm/s of velocity error; compensated, what remains is
    # the IMU's noise between fixes, a fraction of that.
    assert err[0.1][0] < 0.3 * err[0.0][0], err
    assert err[0.1][1] < 0.5 * err[0.0][1], err


@pytest.mark.parametrize("column, counted", [(0, 1), (7, 1), (10, 1), (6, 1)])
def test_a_non_finite_sample_is_rejected_and_counted(core, model, column, counted):
    """A NaN accelerometer (column 0), magnetometer (7), GNSS (10) or baro (6) sample:
    counted in invalid_inputs, never fused, the estimate stays finite."""
    values, par, mag_sigma = model
    tr = truth(5.0, values["imu_rate"], values["g"])
    rows, tr = sensors(tr, values, np.random.default_rng(0), mag_sigma=mag_sigma)
    rows[3000, column] = np.nan
    states = core.run(par, rows, DT, EVERY)
    assert states["invalid_inputs"][-1] == counted
    for field in ("p", "v", "q", "bg", "ba", "P"):
        assert np.all(np.isfinite(states[field])), field
