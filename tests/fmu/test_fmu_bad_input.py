"""Bad input to the FMU: each case in its own process, so that a crash fails the test (a
process forked from one that has imported the probe's libraries: a Python start-up each
would be most of a case's time).

Every refused call must return fmi2Error with a log message naming the variable and the
value, leave every output finite, and leave an instance that a saved FMU state restores.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from forked import ForkServer

PROBE = Path(__file__).parents[1] / "support" / "fmu_probe.py"
ERROR = 3

# scenario -> words the FMU's error message must contain (None: no instance to log with)
EXPECTED = {
    "nan_rpm": ["n1 = nan", "not a finite number"],
    "infinite_rpm": ["n2 = inf", "not a finite number"],
    "negative_rpm": ["n3 = -1", "out of range", ">= 0 rpm"],
    "rpm_above_range": ["n4 = 200000", "<= 100000 rpm"],
    "nan_rpm_before_init": ["n1 = nan"],
    "zero_mass": ["m = 0", "> 0 kg"],
    "negative_mass": ["m = -1", "> 0 kg"],
    "nan_mass": ["m = nan"],
    "zero_inertia": ["Ixx = 0", ">= 1e-09 kg.m2"],
    "negative_inertia": ["Izz = -0.01"],
    "infinite_arm": ["l = inf"],
    "negative_gravity": ["g = -9.81", ">= 0"],
    "zero_internal_step": ["internal_step = 0", "> 0 s"],
    "negative_internal_step": ["internal_step = -0.001"],
    "nan_initial_position": ["Z = nan"],
    "unknown_formulation": ["formulation = 3", "[1, 2]"],
    "parameter_after_init": ["m cannot be set", "fixed parameter"],
    "start_value_after_init": ["X cannot be set", "before fmi2ExitInitializationMode"],
    "calculated_output": ["U1 cannot be set", "calculated output"],
    "unknown_vr_get": ["unknown value reference 9999"],
    "unknown_vr_set": ["unknown value reference 9999"],
    "null_vr": ["vr is NULL"],
    "null_value": ["value is NULL"],
    "null_instance": None,
    "null_state_pointer": ["FMUstate is NULL"],
    "do_step_before_init": ["fmi2DoStep may not be called in the instantiated state"],
    "do_step_wrong_time": ["currentCommunicationPoint = 0.51", "does not match",
                           "time 0.01"],
    "do_step_zero": ["communicationStepSize = 0", "must be > 0"],
    "do_step_negative": ["communicationStepSize = -0.01"],
    "do_step_nan": ["communicationStepSize = nan"],
    "do_step_too_many_substeps": ["1000000000 RK4 sub-steps", "internal_step = 5e-08"],
    "state_blows_up": ["non-finite", "the step was not taken"],
    "deserialize_garbage": ["not a state serialised by this FMU"],
    "deserialize_corrupt": ["serialised state is corrupt"],
    "unknown_log_category": ["unknown log category", "logNoSuchThing"],
    "setup_experiment_after_init": ["fmi2SetupExperiment may not be called",
                                    "step complete"],
    "exit_init_without_enter": ["fmi2ExitInitializationMode may not be called",
                                "instantiated"],
    "terminate_before_init": ["fmi2Terminate may not be called"],
    "directional_derivative": ["not provided"],
}


@pytest.fixture(scope="module")
def python():
    with ForkServer(preload=["fmu_driver"], path=[PROBE.parent]) as server:
        yield server


def probe(python, fmu_path, scenario):
    out = python.run([PROBE, fmu_path, scenario], timeout=60, cwd=PROBE.parent)
    # A negative return code is a signal: the FMU crashed the process.
    assert out.returncode == 0, f"probe exited {out.returncode}: {out.stderr[-2000:]}"
    return json.loads(out.stdout)


def test_every_probe_scenario_is_checked():
    sys.path.insert(0, str(PROBE.parent))
    import fmu_probe

    assert set(fmu_probe.SCENARIOS) == set(EXPECTED)


@pytest.mark.parametrize("scenario", sorted(EXPECTED))
def test_bad_input_is_refused_with_a_message_naming_it(python, fmu_path, scenario):
    report = probe(python, fmu_path, scenario)
    assert report["status"] == ERROR
    words = EXPECTED[scenario]
    if words is not None:
        assert report["errors"], "no error message was logged"
        message = report["errors"][0]
        for word in words:
            assert word in message, (word, message)
    if "outputs_finite" in report:
        assert report["outputs_readable"] and report["outputs_finite"]
    # The saved state restores the instance, and it then goes on exactly as an instance
    # that never saw the bad call.
    assert report["after_finite"]
    assert report["continued_equal"]


def _fmpy_cli(*args, cwd):
    """fmpy's own command line, as a user of another tool runs it on our FMU."""
    return subprocess.run([sys.executable, "-m", "fmpy.cli", *args],
                          capture_output=True, text=True, timeout=120, cwd=cwd)


def test_fmpy_cli_shows_the_fmus_reason_without_debug_logging(fmu_path, tmp_path):
    run = _fmpy_cli("simulate", str(fmu_path), "--start-values", "m", "0", cwd=tmp_path)
    assert run.returncode != 0
    assert "m = 0 is out of range: it must be > 0 kg" in run.stdout + run.stderr
    assert "fmi2Instantiate" not in run.stdout + run.stderr  # the per-call trace stays off


def test_fmpy_cli_debug_logging_adds_the_call_trace(fmu_path, tmp_path):
    run = _fmpy_cli("simulate", str(fmu_path), "--stop-time", "0.01", "--debug-logging",
                    cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "fmi2Instantiate" in run.stdout + run.stderr
