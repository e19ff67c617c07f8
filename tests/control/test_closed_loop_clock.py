"""QuadClosedLoop.fmu's controller on its own sample clock (issue 28): the same flight at any
communication step, in fmpy and in libcosim; samples on t0 + k*controller_period when the
step is no multiple of it; the clock's phase in FMU states; the period's bound; and
quadfmu.simulate flying quadfmu.control's controller at the same period."""

from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
import scipy.linalg
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

import quadfmu
from quadfmu.control import LQR, CascadedPID, Setpoint
from quadfmu.errors import OptionError

SETPOINT = {"X_ref": 1.0, "Z_ref": 1.0}
PERIOD = 0.01  # controller_period's default
STEPS = (0.001, 0.01, 0.1, 0.5, 1.0)  # the communication steps of the issue
STOP = 5.0
MODES = {1: LQR, 2: CascadedPID}
POSE = ("X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r")
RECORDED = [*POSE, "n1", "n2", "n3", "n4", "clock.sample_index"]


def fly(fmu, step, *, mode=1, start_time=0.0, stop_time=STOP, **start):
    """fmpy's simulate_fmu, whose output_interval is its communication step."""
    return fmpy.simulate_fmu(str(fmu), start_values={**SETPOINT, "mode": mode, **start},
                             start_time=start_time, stop_time=stop_time,
                             output_interval=step, output=RECORDED)


@pytest.fixture(scope="module")
def flights(closed_loop_fmu_path):
    """(mode, step) -> the flight from the origin to X_ref = Z_ref = 1 m over 5 s."""
    return {(mode, h): fly(closed_loop_fmu_path, h, mode=mode) for mode in MODES for h in STEPS}


def at(run, times, names=RECORDED):
    """name -> run's values at the given times (on its grid: these runs start at 0), for
    fmpy's results and quadfmu's alike."""
    step = run["time"][1] - run["time"][0]
    rows = np.rint(np.asarray(times) / step).astype(int)
    return {name: np.asarray(run[name])[rows] for name in names}


@pytest.mark.parametrize("mode", MODES)
def test_the_flight_is_bit_for_bit_the_same_at_every_communication_step(flights, mode):
    fine = flights[(mode, 0.001)]
    for h in STEPS:
        run = flights[(mode, h)]
        assert run["time"][-1] == pytest.approx(STOP)
        # Every communication point of the coarser run is a sample instant here.
        same = at(fine, run["time"])
        for name in RECORDED:
            assert np.array_equal(run[name], same[name]), (h, name)
        # The last sample at each point: floor(t / period), 1e-9 for rounding at an instant.
        assert np.array_equal(run["clock.sample_index"], np.floor(run["time"] / PERIOD + 1e-9))


@pytest.mark.parametrize("mode", MODES)
def test_every_communication_step_reaches_the_setpoint_within_2_cm_by_5_s(flights, mode):
    for h in STEPS:
        end = flights[(mode, h)][-1]
        # The bar; coupled once per communication step, 0.5 s and 1 s tumble.
        assert abs(end["X"] - 1.0) < 0.02 and abs(end["Z"] - 1.0) < 0.02, (h, end)
        assert abs(end["Y"]) < 0.02, (h, end)


def test_a_step_off_the_period_keeps_the_samples_on_the_clock(closed_loop_fmu_path):
    # Neither the start nor the step on the 10 ms clock or its 1 ms sub-steps.
    t0, h, n = 0.004, 0.0037, 300
    odd = fly(closed_loop_fmu_path, h, start_time=t0, stop_time=t0 + n * h)
    ref = fly(closed_loop_fmu_path, 0.001, start_time=t0, stop_time=t0 + 1.2)
    since = odd["time"] - t0
    # The last sample at each communication point is k = floor((t - t0) / period), counted
    # from t0 (1e-9: a point within rounding of a sample instant counts as reaching it).
    k = np.floor(since / PERIOD + 1e-9)
    assert np.array_equal(odd["clock.sample_index"], k)
    # The held rotor speeds are the answer to the state at that sample, t0 + k*period: the
    # reference, stepping 1 ms from t0, has every sample instant on its grid. Equal to the
    # rounding of sub-steps split at the communication points (1e-6 rpm; sampling at the
    # communication point instead moves them by rpm).
    held = ref[np.rint(k * PERIOD / 0.001).astype(int)]
    for name in ("n1", "n2", "n3", "n4"):
        assert np.max(np.abs(odd[name] - held[name])) < 1e-6, name
    assert np.ptp(ref["n1"][:200]) > 50.0  # the rotors do move: the check above can fail
    # And the trajectory at the instants both runs share (every 37 ms) agrees to rounding.
    shared = np.arange(0, n + 1, 10)
    same = ref[np.rint(since[shared] / 0.001).astype(int)]
    for name in POSE:
        assert np.max(np.abs(odd[name][shared] - same[name])) < 1e-9, name


def _slave(fmu_path, name):
    md = read_model_description(str(fmu_path))
    unzipped = fmpy.extract(str(fmu_path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr["X_ref"], vr["Z_ref"]], [1.0, 1.0])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, vr


def test_fmu_state_carries_the_clock_phase_and_the_held_rotor_speeds(closed_loop_fmu_path):
    h = 0.0037  # off the clock: a saved state falls between two samples
    refs = None

    def steps(slave, first, count):
        out = []
        for j in range(first, first + count):
            slave.doStep(currentCommunicationPoint=j * h, communicationStepSize=h)
            out.append(slave.getReal(refs))
        return np.array(out)

    a, vr = _slave(closed_loop_fmu_path, "a")
    refs = [vr[name] for name in RECORDED]
    steps(a, 0, 7)  # t = 25.9 ms: sample 2 held, 4.1 ms of the interval to go
    saved = a.getFMUstate()
    blob = a.serializeFMUstate(saved)
    assert a.getReal([vr["clock.sample_index"]]) == [2.0]
    first = steps(a, 7, 40)
    # Back from a later phase of the clock, then onward again: the same samples.
    a.setFMUstate(saved)
    assert np.array_equal(steps(a, 7, 40), first)
    # And in a fresh instance, from the serialised bytes.
    b, _ = _slave(closed_loop_fmu_path, "b")
    b.setFMUstate(b.deSerializeFMUstate(blob))
    assert np.array_equal(steps(b, 7, 40), first)
    assert first[-1][RECORDED.index("clock.sample_index")] == math.floor(47 * h / PERIOD)
    for slave in (a, b):
        slave.terminate()
        slave.freeInstance()


def _limit(fmu_path) -> float:
    by = {v.name: v for v in read_model_description(str(fmu_path)).modelVariables}
    return float(by["controller_period"].max)


@pytest.mark.parametrize("period", [0.11, 0.5, 0.0])
def test_a_period_the_loop_cannot_be_stable_with_is_refused(closed_loop_fmu_path, period):
    logs = []
    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(closed_loop_fmu_path), start_values={"controller_period": period},
                          stop_time=0.1,
                          logger=lambda *args: logs.append(args[-1].decode()))
    assert any(f"controller_period = {period:g}" in line for line in logs), logs


def test_a_period_finer_than_the_start_time_resolves_is_refused(closed_loop_fmu_path):
    # Near 1e12 s a double resolves 1.2e-4 s: a 1 ms grid there is rounding, not a clock.
    logs = []
    with pytest.raises(FMICallException):
        fmpy.simulate_fmu(str(closed_loop_fmu_path), start_time=1e12, stop_time=1e12 + 1.0,
                          output_interval=0.5, start_values={"controller_period": 0.001},
                          logger=lambda *args: logs.append(args[-1].decode()))
    assert any("controller_period = 0.001" in line and "startTime = 1000000000000" in line
               for line in logs), logs


@pytest.mark.parametrize("mode", MODES)
def test_both_controllers_still_fly_at_the_longest_period_allowed(closed_loop_fmu_path, mode):
    limit = _limit(closed_loop_fmu_path)
    end = fly(closed_loop_fmu_path, 0.5, mode=mode, stop_time=10.0, controller_period=limit)[-1]
    # Stable, if slower than at 10 ms: the setpoint to 2 cm by 10 s.
    assert abs(end["X"] - 1.0) < 0.02 and abs(end["Z"] - 1.0) < 0.02 and abs(end["Y"]) < 0.02


def test_the_bound_lies_below_where_the_sampled_lqr_loop_goes_unstable(closed_loop_fmu_path):
    """The LQR's hover loop sampled with a zero-order hold, x_k+1 = (Phi - Gamma K) x_k:
    stable at the table's bound, unstable 10 % beyond it (it crosses at 0.109 s)."""
    ctrl = LQR("paper")
    A, B, K = ctrl.model.A, ctrl.model.B, ctrl.K
    nx, nu = B.shape

    def spectral_radius(period):
        block = np.zeros((nx + nu, nx + nu))
        block[:nx, :nx], block[:nx, nx:] = A * period, B * period
        held = scipy.linalg.expm(block)  # [[Phi, Gamma], [0, I]]
        return max(abs(np.linalg.eigvals(held[:nx, :nx] - held[:nx, nx:] @ K)))

    limit = _limit(closed_loop_fmu_path)
    assert spectral_radius(limit) < 0.9 < 1.0 < spectral_radius(1.1 * limit)


@pytest.mark.parametrize("mode", MODES)
def test_quadfmu_simulate_flies_the_same_controller_at_the_same_period(flights, mode):
    ctrl = MODES[mode]("paper", setpoint=Setpoint(X=1.0, Z=1.0))
    sampled = quadfmu.simulate(ctrl, stop_time=STOP, step=0.001, controller_period=PERIOD)
    ctrl.reset()
    every_step = quadfmu.simulate(ctrl, stop_time=STOP, step=PERIOD)
    for python, h in ((sampled, 0.001), (every_step, 0.1)):
        fmu = flights[(mode, h)]
        theirs = at(python, fmu["time"], POSE[:3])
        # The same cores to rounding (3e-14 m seen); a sample's delay moves it by cm.
        for name in POSE[:3]:
            assert np.max(np.abs(fmu[name] - theirs[name])) < 1e-9, (h, name)


def test_simulate_checks_the_controller_period():
    ctrl = LQR("paper")
    with pytest.raises(OptionError, match="whole multiple"):
        quadfmu.simulation.check(ctrl, step=0.003, controller_period=0.01)
    with pytest.raises(OptionError, match="controller_period"):
        quadfmu.simulation.check((3760.0,) * 4, controller_period=0.01)
    with pytest.raises(OptionError, match="controller_period"):
        quadfmu.simulation.check(ctrl, controller_period=-0.01)
    assert quadfmu.simulation.check(ctrl, step=0.002, controller_period=0.01).steps_per_sample == 5


@pytest.mark.parametrize("step", STEPS)
def test_libcosim_flies_it_as_fmpy_does(closed_loop_fmu_path, flights, step):
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    step_ns = round(step * 1e9)
    execution = cosim.CosimExecution.from_step_size(step_ns)
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(closed_loop_fmu_path),
                                                      instance_name="loop"))
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    for name, value in SETPOINT.items():
        execution.real_initial_value(index, vr[name], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    fmpy_run = flights[(1, step)]
    for k in range(1, len(fmpy_run)):
        assert execution.step(1)
        got = observer.last_real_values(index, [vr[name] for name in RECORDED])
        # libcosim's times are k*step in integer nanoseconds, fmpy's k*step in doubles: the
        # clock takes both as the same grid points, so the flight is the same bit for bit.
        assert got == [fmpy_run[name][k] for name in RECORDED], k
