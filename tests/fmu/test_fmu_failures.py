"""Every fmi2 call that can fail, made to fail (tests/support/fmu_failures.py, in a subprocess): the
status the standard asks for and a log message that says why. Bad values and call order are
tested by test_fmu_bad_input.py and test_fmu_fuzz.py as well."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parents[1] / "support" / "fmu_failures.py"
ERROR, DISCARD = 3, 2

# case -> (status, words the message must hold); status "refused": fmi2Instantiate gave NULL
# (or an allocation failed) and the logger, where there was one, said why.
EXPECTED = {
    "instantiate_without_callbacks": ("refused", []),
    "instantiate_with_empty_name": ("refused", ["instanceName must be a non-empty string"]),
    "instantiate_with_unknown_type": ("refused", ["fmuType must be"]),
    "instantiate_out_of_memory": ("refused", ["fmi2Instantiate: out of memory"]),
    "instantiate_out_of_memory_for_the_name": ("refused", ["fmi2Instantiate: out of memory"]),
    "get_fmu_state_out_of_memory": ("refused", ["fmi2GetFMUstate: out of memory"]),
    "deserialize_out_of_memory": ("refused", ["fmi2DeSerializeFMUstate: out of memory"]),
    "set_debug_logging_null_categories": (ERROR, ["categories is NULL"]),
    "set_debug_logging_null_category": (ERROR, ["categories[0] is NULL"]),
    "setup_experiment_nan_start": (ERROR, ["startTime = nan is not finite"]),
    "setup_experiment_stop_before_start": (ERROR, ["stopTime = 1", ">= startTime = 2"]),
    "enter_initialization_twice": (ERROR, ["may not be called in the initialization mode"]),
    "exit_initialization_non_finite_state": (ERROR, ["initial state is not finite"]),
    "get_real_before_initialization": (ERROR, ["fmi2GetReal may not be called in the "
                                               "instantiated state"]),
    "get_integer_unknown_vr": (ERROR, ["unknown value reference 4242"]),
    "set_integer_unknown_vr": (ERROR, ["unknown value reference 4242"]),
    "set_integer_parameter_after_init": (ERROR, ["formulation cannot be set", "fixed parameter"]),
    "set_real_local_state": (ERROR, ["state.X cannot be set", "fmi2SetContinuousStates"]),
    "set_real_after_terminate": (ERROR, ["may not be called in the terminated state"]),
    "getboolean_with_a_variable": (ERROR, ["no Boolean variables"]),
    "setboolean_with_a_variable": (ERROR, ["no Boolean variables"]),
    "getstring_with_a_variable": (ERROR, ["no String variables"]),
    "setstring_with_a_variable": (ERROR, ["no String variables"]),
    "set_fmu_state_null": (ERROR, ["FMUstate is NULL"]),
    "set_fmu_state_not_a_state": (ERROR, ["not a state of this FMU"]),
    "set_fmu_state_of_the_other_interface": (ERROR, ["saved by a Model Exchange instance"]),
    "free_fmu_state_null": (ERROR, ["FMUstate is NULL"]),
    "serialized_size_null": (ERROR, ["size is NULL"]),
    "serialize_wrong_size": (ERROR, ["size = 16, expected"]),
    "serialize_null_buffer": (ERROR, ["serializedState is NULL"]),
    "deserialize_null": (ERROR, ["serializedState is NULL"]),
    "do_step_past_stop_time": (ERROR, ["goes past stopTime = 0.5"]),
    "do_step_nan_time": (ERROR, ["currentCommunicationPoint = nan"]),
    "do_step_on_model_exchange": (ERROR, ["co-simulation function", "Model Exchange"]),
    "cancel_step": (ERROR, ["never returns fmi2Pending"]),
    "set_real_input_derivatives": (ERROR, ["canInterpolateInputs = false"]),
    "get_real_output_derivatives": (ERROR, ["maxOutputDerivativeOrder = 0"]),
    # The status inquiries answer fmi2Discard for a kind they do not report (FMI 2.0, 4.2.3).
    "get_status_null": (ERROR, ["value is NULL"]),
    "get_real_status_wrong_kind": (DISCARD, ["not a real status"]),
    "get_integer_status": (DISCARD, ["not an integer status"]),
    "get_boolean_status_before_init": (ERROR, ["may not be called in the instantiated state"]),
    "get_string_status_null": (ERROR, ["value is NULL"]),
    "enter_event_mode_on_co_simulation": (ERROR, ["Model Exchange function", "co-simulation"]),
    "new_discrete_states_null": (ERROR, ["eventInfo is NULL"]),
    "enter_continuous_time_mode_twice": (ERROR, ["continuous-time mode state"]),
    "completed_integrator_step_null": (ERROR, ["enterEventMode is NULL"]),
    "set_time_nan": (ERROR, ["time = nan is not finite"]),
    "set_continuous_states_wrong_count": (ERROR, ["the array has", "this FMU has"]),
    "set_continuous_states_null": (ERROR, ["the array is NULL"]),
    "get_derivatives_wrong_count": (ERROR, ["the array has", "this FMU has"]),
    "get_continuous_states_null": (ERROR, ["the array is NULL"]),
    "get_nominals_wrong_count": (ERROR, ["the array has 1 elements"]),
    "get_event_indicators": (ERROR, ["no event indicators"]),
}


def run_cases(fmu_path, names):
    out = subprocess.run([sys.executable, str(SCRIPT), str(fmu_path), *names],
                         capture_output=True, text=True, timeout=120, cwd=SCRIPT.parent)
    reports = {r["case"]: r for r in map(json.loads, out.stdout.splitlines())}
    return out, reports


@pytest.fixture(scope="module")
def reports(fmu_path):
    """All cases in one process; if it dies, each case alone, so that a crash is pinned on
    its case."""
    out, found = run_cases(fmu_path, sorted(EXPECTED))
    if out.returncode != 0:
        found = {}
        for name in EXPECTED:
            alone, report = run_cases(fmu_path, [name])
            found[name] = report.get(name, {"crash": alone.returncode, "stderr": alone.stderr})
    return found


def test_every_failure_case_is_checked():
    sys.path.insert(0, str(SCRIPT.parent))
    import fmu_failures

    assert set(fmu_failures.CASES) == set(EXPECTED)


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_fmi2_call_fails_as_the_standard_asks(reports, case):
    report = reports[case]
    assert "crash" not in report, report
    status, words = EXPECTED[case]
    if status == "refused":
        assert report["refused"]
    else:
        assert report["status"] == status, report
    for word in words:
        assert any(word in m for m in report["messages"]), (word, report["messages"])
