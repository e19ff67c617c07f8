"""QuadEstimator.fmu through fmpy: its interface read back against estimator.toml, the filter
it runs bit for bit the core's (tests/c/ekf_harness.c) in FMI 2.0 and 3.0, bad input refused
with the variable named, FMU states, wrong call order, many instances and threads. Its call
sequences are fuzzed, as built and sanitized, with the other FMUs' in
tests/control/test_controller_robustness.py."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from ekf_core_binding import PARAM_FIELDS, Core, params, table_defaults
from ekf_synthetic import FIELD, sensors, truth
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from fmu_driver import fmi2_slave
from fmu_tables import assert_variables_are_its_table

import quadfmu_build
from quadfmu.fmu.system import STATE_NAMES

INPUTS = ["imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz", "baro_alt", "mag_x",
          "mag_y", "mag_z", "gps_X", "gps_Y", "gps_Z", "gps_Xdot", "gps_Ydot", "gps_Zdot",
          "gps_fix"]
FIELD_PARAMS = {"mag_declination": FIELD[2], "mag_inclination": FIELD[1]}
COMPARED = [*STATE_NAMES, "qw", "qx", "qy", "qz", "gyro_bias_x", "accel_bias_y", "var_X",
            "var_att_z", "nis_gps", "innov_heading"]


@pytest.fixture(scope="module")
def flight():
    """4 s of the synthetic flight's sensor outputs (tests/support/ekf_synthetic.py) at 1 kHz."""
    values = {**table_defaults(), **FIELD_PARAMS}
    tr = truth(4.0, values["imu_rate"], values["g"])
    F, inclination, _ = FIELD
    rows, _ = sensors(tr, values, np.random.default_rng(5),
                      mag_sigma=values["mag_heading_noise"] * F * np.cos(inclination))
    return rows


def drive(fmu, vr, rows, step, *, every=1):
    """The FMU flown through the rows at communication step `step` (a multiple of the rows'
    1 ms: the row at each communication point is held over the step), outputs COMPARED read
    after each step."""
    out = []
    stride = int(round(step / 1e-3))
    for k in range(0, len(rows), stride):
        fmu.setReal([vr[n] for n in INPUTS], list(rows[k]))
        fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=step)
        out.append(fmu.getReal([vr[n] for n in COMPARED]))
    return np.array(out)


def start(fmu, vr, **values):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for name, value in {**FIELD_PARAMS, **values}.items():
        fmu.setReal([vr[name]], [value])
    fmu.exitInitializationMode()


def test_estimator_fmus_validate(estimator_fmu_path, estimator_fmu3_path):
    assert validate_fmu(str(estimator_fmu_path)) == []
    assert validate_fmu(str(estimator_fmu3_path)) == []


def test_estimator_interface_matches_its_table(estimator_fmu_path):
    md = read_model_description(estimator_fmu_path)
    assert md.modelExchange is None and md.coSimulation.modelIdentifier == "QuadEstimator"
    assert_variables_are_its_table(md, quadfmu_build.ESTIMATOR_TOML)
    # The controller's inputs, by name, among the outputs: an SSP swaps truth for estimate by
    # its connections alone.
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert set(STATE_NAMES) <= set(outputs) and {"qw", "qx", "qy", "qz"} <= set(outputs)
    # No direct feedthrough: the outputs are the filter's memory.
    for out in md.outputs:
        assert out.dependencies == [], out.variable.name
    # Every core parameter is a table parameter of the same name.
    parameters = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert set(PARAM_FIELDS) | {"X0", "Y0", "Z0"} == parameters


def test_fmu_runs_the_core_bit_for_bit(estimator_fmu_path, flight, tmp_path):
    fmu, vr = fmi2_slave(estimator_fmu_path, "bits")
    start(fmu, vr)
    got = drive(fmu, vr, flight, 1e-3)
    fmu.terminate()
    fmu.freeInstance()
    states = Core(tmp_path).run(params(**FIELD_PARAMS), flight, 1e-3, 1)
    from ekf_synthetic import quat_to_matrix  # the core's Euler angles, as the FMU's
    R = quat_to_matrix(states["q"])
    expect = {"X": states["p"][:, 0], "Zdot": states["v"][:, 2], "qw": states["q"][:, 0],
              "qz": states["q"][:, 3], "gyro_bias_x": states["bg"][:, 0],
              "accel_bias_y": states["ba"][:, 1], "var_X": states["P"][:, 0],
              "nis_gps": states["nis_gps"], "innov_heading": states["innov_heading"]}
    for name, column in expect.items():
        np.testing.assert_array_equal(got[:, COMPARED.index(name)], column, err_msg=name)
    # The attitude outputs are eq. (7)'s angles of that quaternion (to atan2's rounding).
    np.testing.assert_allclose(got[:, COMPARED.index("psi")], np.arctan2(R[:, 1, 0], R[:, 0, 0]),
                               atol=1e-12)


def test_fmi3_fmu_equals_fmi2_and_a_long_step_holds_the_inputs(estimator_fmu_path,
                                                                estimator_fmu3_path, flight):
    """FMI 3.0 and 2.0 give the same bits; at a 10 ms step the filter runs 10 predictions per
    step with the inputs held (the sub-step count of imu_rate)."""
    fmu2, vr = fmi2_slave(estimator_fmu_path, "two")
    start(fmu2, vr)
    two = drive(fmu2, vr, flight, 0.01)
    fmu2.freeInstance()
    md = read_model_description(estimator_fmu3_path)
    fmu3 = FMU3Slave(guid=md.guid, unzipDirectory=extract(estimator_fmu3_path),
                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName="three")
    fmu3.instantiate()
    vr3 = {v.name: v.valueReference for v in md.modelVariables}
    fmu3.enterInitializationMode(startTime=0.0)
    for name, value in FIELD_PARAMS.items():
        fmu3.setFloat64([vr3[name]], [value])
    fmu3.exitInitializationMode()
    three = []
    for k in range(0, len(flight), 10):
        fmu3.setFloat64([vr3[n] for n in INPUTS], list(flight[k]))
        fmu3.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=0.01)
        three.append(fmu3.getFloat64([vr3[n] for n in COMPARED]))
    fmu3.terminate()
    fmu3.freeInstance()
    np.testing.assert_array_equal(np.array(three), two)
    # Ten held predictions per step still track the flight (the fixes keep the position).
    assert np.all(np.isfinite(two)) and abs(two[-1, COMPARED.index("Z")] - 1.0) < 1.0


def _refused(fmu_path, act):
    logs = []
    fmu, vr = fmi2_slave(fmu_path, "bad", logs)
    try:
        with pytest.raises(FMICallException):
            act(fmu, vr)
    finally:
        fmu.freeInstance()
    return " ".join(logs)


@pytest.mark.parametrize("name", ["imu_ax", "gps_X", "mag_z", "baro_alt"])
def test_non_finite_input_is_refused_by_name(estimator_fmu_path, name):
    def act(fmu, vr):
        start(fmu, vr)
        fmu.setReal([vr[name]], [float("nan")])

    assert f"{name} = nan is not a finite number" in _refused(estimator_fmu_path, act)


def test_latency_beyond_the_history_is_refused_at_initialisation(estimator_fmu_path):
    def act(fmu, vr):
        start(fmu, vr, gps_latency=0.5)

    assert "gps_latency = 0.5 s at imu_rate = 1000 Hz" in _refused(estimator_fmu_path, act)


def test_step_before_initialisation_is_refused(estimator_fmu_path):
    def act(fmu, vr):
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)

    assert "fmi2DoStep" in _refused(estimator_fmu_path, act)


def test_fmu_state_restores_the_whole_filter(estimator_fmu_path, flight):
    """Saved at 2 s (the latency's history, the covariance, the counters included), the rest
    of the flight from it gives the same bits, also through a serialised state."""
    fmu, vr = fmi2_slave(estimator_fmu_path, "state")
    start(fmu, vr)
    drive(fmu, vr, flight[:2000], 1e-3)
    saved = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(saved)
    first = drive_from(fmu, vr, flight, 2000)
    fmu.setFMUstate(saved)
    again = drive_from(fmu, vr, flight, 2000)
    fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
    thrice = drive_from(fmu, vr, flight, 2000)
    fmu.freeFMUstate(saved)
    fmu.freeInstance()
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(thrice, first)


def drive_from(fmu, vr, rows, k0):
    out = []
    for k in range(k0, len(rows), 10):
        fmu.setReal([vr[n] for n in INPUTS], list(rows[k]))
        fmu.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=0.01)
        out.append(fmu.getReal([vr[n] for n in COMPARED]))
    return np.array(out)


def test_garbage_fmu_state_is_refused(estimator_fmu_path):
    fmu, vr = fmi2_slave(estimator_fmu_path, "garbage")
    start(fmu, vr)
    blob = bytearray(fmu.serializeFMUstate(fmu.getFMUstate()))
    # The bytes of a NaN where the filter's memory is (past the header and the variables):
    # a quaternion, covariance or history entry that is not a number.
    blob[-8 * 400: -8 * 399] = np.array([np.nan]).tobytes()
    with pytest.raises(FMICallException):
        fmu.deSerializeFMUstate(bytes(blob))
    fmu.freeInstance()


def test_many_instances_in_threads_each_fly_their_own(estimator_fmu_path, flight):
    """Eight instances in eight threads, each with its own sensor stream (a scaled GNSS
    offset): each equals the same stream flown alone, bit for bit."""
    md = read_model_description(estimator_fmu_path)
    unzipped = extract(estimator_fmu_path)

    def rows_of(i):
        rows = flight[:1500].copy()
        rows[:, 10] += 0.01 * i
        return rows

    def fly(i, results):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                        modelIdentifier="QuadEstimator", instanceName=f"t{i}")
        fmu.instantiate()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        start(fmu, vr)
        results[i] = drive(fmu, vr, rows_of(i), 1e-3)
        fmu.freeInstance()

    threaded: dict[int, np.ndarray] = {}
    threads = [threading.Thread(target=fly, args=(i, threaded)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    alone: dict[int, np.ndarray] = {}
    for i in (0, 7):
        fly(i, alone)
        np.testing.assert_array_equal(threaded[i], alone[i])
    assert not np.array_equal(threaded[0], threaded[7])
