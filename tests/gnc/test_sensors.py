"""QuadSensors.fmu through fmpy: with its errors off every sensor reports the truth on its
clock (the GNSS exactly gps_latency late); with them on its samples are those of the numpy
reference quadfmu.sensors, one by one; the same seed gives the same bits at any communication
step in FMI 2.0 and 3.0; outages, bad input and bad FMU states are handled (docs/sensors.md)."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_driver import Fmi3, Slave
from fmu_tables import assert_variables_are_its_table

import quadfmu_build
from quadfmu.model import reference as ref
from quadfmu.model import sensors

TRUTH = ("X", "Y", "Z", "Xdot", "Ydot", "Zdot", "p", "q", "r", "qw", "qx", "qy", "qz",
         "ax_B", "ay_B", "az_B")
IMU = ("imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz")
GPS = ("gps_X", "gps_Y", "gps_Z", "gps_Xdot", "gps_Ydot", "gps_Zdot")
OUTPUTS = (*IMU, "imu_time", "baro_p", "baro_alt", "mag_x", "mag_y", "mag_z", *GPS,
           "gps_lat", "gps_lon", "gps_alt", "gps_fix", "gps_time")


def defaults() -> dict:
    """The table's parameter defaults by name."""
    spec = quadfmu_build.load_spec(quadfmu_build.SENSORS_TOML)
    return {v["name"]: v["start"] for v in spec["variable"] if v["causality"] == "parameter"}


def random_truth(rng, n) -> list[dict]:
    """n random truths: any pose, a unit quaternion, rates and forces of flight's size."""
    rows = []
    for _ in range(n):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        values = dict(zip(TRUTH, [*rng.uniform(-50, 50, 3), *rng.uniform(-5, 5, 3),
                                  *rng.uniform(-3, 3, 3), *quat, *rng.uniform(-20, 20, 3)],
                          strict=True))
        rows.append(values)
    return rows


def open_sensors(version, fmu2, fmu3, **values):
    return (Slave(fmu2) if version == "2.0" else Fmi3(fmu3, name="sensors3")).initialize(**values)


def test_the_fmu_validates_and_matches_its_table(sensors_fmu_path):
    assert validate_fmu(str(sensors_fmu_path)) == []
    md = read_model_description(str(sensors_fmu_path))
    assert_variables_are_its_table(md, quadfmu_build.SENSORS_TOML)
    built = {v.name: (v.valueReference, v.causality, v.unit) for v in md.modelVariables}
    # The estimator reads these names (issue 25): a rename breaks the GNC system.
    assert set(OUTPUTS) <= {n for n, (_, c, _) in built.items() if c == "output"}
    assert set(TRUTH) | {"gps_enabled"} == {n for n, (_, c, _) in built.items() if c == "input"}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_with_the_errors_off_every_sensor_reports_the_truth_on_its_clock(
        version, sensors_fmu_path, sensors_fmu3_path):
    """A new random truth at every 1 ms point: the IMU (1 kHz) gives it at once, the others
    hold their last sample's truth, the GNSS the truth of exactly gps_latency before."""
    par = defaults()
    h, n = 0.001, 400
    truth = random_truth(np.random.default_rng(7), n + 1)
    s = open_sensors(version, sensors_fmu_path, sensors_fmu3_path, errors=0, **truth[0])
    m_E = sensors.earth_field(par)
    fixes_seen = 0
    for k in range(n + 1):
        if k:
            s.step(h, (k - 1) * h)
            s.set(**truth[k])
        out = dict(zip(OUTPUTS, s.getn(OUTPUTS), strict=True))
        now = truth[k]
        # The IMU at every point: the truth as set there, bit for bit.
        assert [out[n] for n in IMU] == [now[n] for n in ("ax_B", "ay_B", "az_B", "p", "q", "r")]
        assert out["imu_time"] == pytest.approx(k * h, abs=1e-12)
        # The magnetometer (100 Hz) and the barometer (50 Hz): the truth of their last sample.
        mag_row = truth[(k // 10) * 10]
        R = ref.rotation_from_quaternion([mag_row[n] for n in ("qw", "qx", "qy", "qz")])
        # 1e-15 gauss: R from the quaternion in C and in numpy round differently (~1e-16).
        np.testing.assert_allclose([out["mag_x"], out["mag_y"], out["mag_z"]], R.T @ m_E,
                                   rtol=0, atol=1e-15)
        baro_row = truth[(k // 20) * 20]
        # 1e-13 relative: quad_math's log and exp against the C runtime's pow (an ulp each).
        assert out["baro_p"] == pytest.approx(
            float(sensors.isa_pressure(par["alt0"] + baro_row["Z"])), rel=1e-13)
        # 1e-9 m: the ISA and its inverse through log and exp, each within an ulp or so.
        assert out["baro_alt"] == pytest.approx(par["alt0"] + baro_row["Z"], abs=1e-9)
        # The GNSS: the fix measured at k_fix/10 s, reported 0.1 s later.
        k_fix = math.floor((k * h - par["gps_latency"]) * par["gps_rate"] + 1e-6)
        if k_fix < 0:
            assert out["gps_fix"] == 0.0
            continue
        fixes_seen += 1
        then = truth[round(k_fix / par["gps_rate"] / h)]
        assert out["gps_fix"] == 1.0
        assert out["gps_time"] == pytest.approx(k_fix / par["gps_rate"], abs=1e-12)
        assert [out[n] for n in GPS] == [then[n] for n in ("X", "Y", "Z", "Xdot", "Ydot",
                                                            "Zdot")]
        # The geodetic fix is the E-frame one: the forward transform (closed form) of the
        # FMU's inverse back to ENU, to 1e-6 m (its iteration converges to ~1e-9 m).
        back = sensors.enu_of_geodetic(par, out["gps_lat"], out["gps_lon"], out["gps_alt"])
        np.testing.assert_allclose(back, [then["X"], then["Y"], then["Z"]], rtol=0, atol=1e-6)
    assert fixes_seen > 250
    s.free()


def test_gnss_latency_is_exact_to_the_sample_at_any_step_and_rate(sensors_fmu_path):
    """20 Hz fixes 0.25 s late at a 5 ms step: the fix reported at t is the vehicle's at the
    last fix instant at or before t - 0.25 s, whose truth was set at that very point."""
    h, n, rate, latency = 0.005, 200, 20.0, 0.25
    X = np.random.default_rng(3).uniform(-10, 10, n + 1)
    s = Slave(sensors_fmu_path).initialize(errors=0, gps_rate=rate, gps_latency=latency, X=X[0])
    for k in range(1, n + 1):
        s.step(h, (k - 1) * h)
        s.set(X=X[k])
        gps_X, gps_time, fix = s.getn(["gps_X", "gps_time", "gps_fix"])
        k_fix = math.floor((k * h - latency) * rate + 1e-6)
        if k_fix >= 0:
            assert fix == 1.0
            assert gps_time == pytest.approx(k_fix / rate, abs=1e-12)
            assert gps_X == X[round(k_fix / rate / h)]
    s.free()


def run_record(version, fmu2, fmu3, h, stop, values, truth_at):
    """The outputs at every 20 ms of a run at step h, the truth set at each point."""
    s = open_sensors(version, fmu2, fmu3, **values, **truth_at(0.0))
    rows = [s.getn(OUTPUTS)]
    n = round(stop / h)
    every = round(0.02 / h)
    for k in range(n):
        s.step(h, k * h)
        s.set(**truth_at((k + 1) * h))
        if (k + 1) % every == 0:
            rows.append(s.getn(OUTPUTS))
    s.free()
    return np.array(rows)


def piecewise_truth(seed):
    """A truth that changes only at multiples of 20 ms, so that every step of 1, 10 or 20 ms
    holds the same inputs over the same samples."""
    rows = random_truth(np.random.default_rng(seed), 200)
    return lambda t: rows[math.floor(t / 0.02 + 1e-9)]


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_same_seed_gives_the_same_bits_at_steps_of_1_10_and_20_ms(
        version, sensors_fmu_path, sensors_fmu3_path):
    truth = piecewise_truth(11)
    runs = {h: run_record(version, sensors_fmu_path, sensors_fmu3_path, h, 1.0, {"seed": 42},
                          truth) for h in (0.001, 0.01, 0.02)}
    for h in (0.01, 0.02):
        np.testing.assert_array_equal(runs[h], runs[0.001], err_msg=f"step {h}")
    # Not a constant: the errors moved the IMU from sample to sample.
    assert np.unique(runs[0.001][:, 0]).size > 40
    if version == "3.0":
        other = run_record("2.0", sensors_fmu_path, sensors_fmu3_path, 0.01, 1.0,
                           {"seed": 42}, truth)
        np.testing.assert_array_equal(runs[0.01], other, err_msg="FMI 3.0 against 2.0")


def test_the_samples_are_the_numpy_references_one_by_one(sensors_fmu_path):
    """Errors on (the defaults, seed 5), a new truth every 1 ms: every IMU sample, every
    magnetometer and barometer sample, every fix, against quadfmu.sensors."""
    par = {**defaults(), "seed": 5}
    h, n = 0.001, 600
    truth = random_truth(np.random.default_rng(9), n + 1)
    s = Slave(sensors_fmu_path).initialize(seed=5, **truth[0])
    rows = [s.getn(OUTPUTS)]
    for k in range(1, n + 1):
        s.step(h, (k - 1) * h)
        s.set(**truth[k])
        rows.append(s.getn(OUTPUTS))
    s.free()
    out = {name: np.array(col) for name, col in zip(OUTPUTS, zip(*rows, strict=True),
                                                    strict=True)}

    def col(names, rows_of=truth):
        return np.array([[r[n] for n in names] for r in rows_of])

    # 1e-12 of the value: the reference's log and exp (numpy's) and the FMU's (quad_math's)
    # differ by an ulp; the biases carry it over 600 samples (~1e-14). A swapped axis, a
    # missing misalignment or bias term differs by 1e-4 or more.
    def close(got, expected, scale):
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * scale)

    accel = sensors.channel_samples(par, "accel", col(("ax_B", "ay_B", "az_B")))
    gyro = sensors.channel_samples(par, "gyro", col(("p", "q", "r")))
    close(np.stack([out[n] for n in IMU[:3]], -1), accel, 20.0)
    close(np.stack([out[n] for n in IMU[3:]], -1), gyro, 3.0)
    mag_truth = [ref.rotation_from_quaternion([r[n] for n in ("qw", "qx", "qy", "qz")]).T
                 @ sensors.earth_field(par) for r in truth[::10]]
    mag = sensors.channel_samples(par, "mag", mag_truth)
    close(np.stack([out[n] for n in ("mag_x", "mag_y", "mag_z")], -1)[::10], mag, 1.0)
    baro = sensors.channel_samples(par, "baro", sensors.isa_pressure(
        par["alt0"] + col(("Z",), truth[::20])[:, 0]))
    close(out["baro_p"][::20], baro, 1e5)
    fixes = sensors.gps_fixes(par, col(("X", "Y", "Z"), truth[::100]),
                              col(("Xdot", "Ydot", "Zdot"), truth[::100]))
    reported = np.stack([out[n] for n in GPS], -1)[100::100]  # fix j reported at j/10 + 0.1
    close(reported, fixes[: len(reported)], 50.0)
    # The errors are there: the IMU differs from the truth.
    assert np.max(np.abs(accel - col(("ax_B", "ay_B", "az_B")))) > 0.01


def test_an_outage_reports_no_fix_and_holds_the_last_one(sensors_fmu_path):
    """gps_enabled = 0 over [1, 2) s: the fixes measured then come out 0.1 s later without a
    fix, holding the one measured at 0.9 s; the fix of 2.0 s is reported at 2.1 s."""
    h = 0.01
    s = Slave(sensors_fmu_path).initialize(errors=0)
    for k in range(300):
        t = k * h
        s.set(X=t, gps_enabled=0.0 if 1.0 <= t + 1e-9 < 2.0 else 1.0)
        gps_X, fix, gps_time = s.getn(["gps_X", "gps_fix", "gps_time"])
        measured = math.floor((t - 0.1) * 10 + 1e-6) / 10
        if 1.0 <= measured + 1e-9 < 2.0:
            assert (fix, gps_time, gps_X) == (0.0, pytest.approx(0.9), pytest.approx(0.9)), t
        elif measured >= 0:
            assert (fix, gps_X) == (1.0, pytest.approx(measured)), t
        s.step(h, t)
    s.free()


def test_a_non_finite_input_is_refused_by_name(sensors_fmu_path):
    for name in ("ax_B", "qw", "gps_enabled"):
        s = Slave(sensors_fmu_path).initialize()
        assert s.raw_set_real([name], [math.inf if name == "qw" else math.nan]) == 3
        assert any(name in m and "not a finite number" in m for m in s.errors()), s.errors()
        s.free()


def test_a_delay_line_too_short_for_the_latency_is_refused_by_name(sensors_fmu_path):
    s = Slave(sensors_fmu_path)
    assert s.raw_initialize(gps_latency=1.0, gps_rate=20.0) == 3
    assert any("gps_latency" in m for m in s.errors())
    s.free()


def test_a_garbage_fmu_state_is_refused_and_changes_nothing(sensors_fmu_path):
    s = Slave(sensors_fmu_path).initialize()
    s.step(0.05)
    state = s.fmu.getFMUstate()
    blob = bytearray(s.fmu.serializeFMUstate(state))
    s.fmu.freeFMUstate(state)
    before = s.getn(OUTPUTS)
    # Each generator half is a whole number below 2^32: corrupting one byte in the middle of
    # the state's doubles gives something that is not (or a counter that is not whole).
    bad = 0
    for offset in range(len(blob) // 2, len(blob) - 8, 97):
        garbage = bytearray(blob)
        garbage[offset] ^= 0x5A
        try:
            restored = s.fmu.deSerializeFMUstate(bytes(garbage))
        except Exception:  # refused at deserialisation: fine
            bad += 1
            continue
        try:
            s.fmu.setFMUstate(restored)
        except Exception:
            bad += 1
        s.fmu.freeFMUstate(restored)
        assert np.all(np.isfinite(s.getn(OUTPUTS)))
    assert bad > 0
    s.free()
    fresh = Slave(sensors_fmu_path).initialize()
    fresh.step(0.05)
    assert fresh.getn(OUTPUTS) == before


def test_many_instances_on_threads_give_each_its_own_bits(sensors_fmu_path):
    truth = piecewise_truth(5)

    def run(seed, out):
        out[seed] = run_record("2.0", sensors_fmu_path, None, 0.01, 0.4, {"seed": seed}, truth)

    alone = {}
    for seed in range(4):
        run(seed, alone)
    together = {}
    threads = [threading.Thread(target=run, args=(seed, together)) for seed in range(4)
               for _ in range(1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for seed in range(4):
        np.testing.assert_array_equal(together[seed], alone[seed])
    assert not np.array_equal(alone[0], alone[1])


def test_the_magnetic_field_defaults_are_the_world_magnetic_models_at_home():
    pygeomag = pytest.importorskip("pygeomag")
    par = defaults()
    field = pygeomag.GeoMag().calculate(glat=par["lat0"], glon=par["lon0"], alt=0.12,
                                        time=2026.0)
    # The table rounds to 5 significant digits (1e-5 gauss, 1e-3 deg).
    assert par["mag_intensity"] == pytest.approx(field.f * 1e-5, abs=1e-5)
    assert par["mag_declination"] == pytest.approx(field.d, abs=1e-3)
    assert par["mag_inclination"] == pytest.approx(field.i, abs=1e-3)


def test_fmu_path_finds_the_sensors():
    from quadfmu import fmu

    assert "QuadSensors" in fmu.fmu_versions()
    assert sorted(fmu.fmu_versions()["QuadSensors"]) == ["2.0", "3.0"]

