"""QuadController.fmu, QuadClosedLoop.fmu, QuadSensors.fmu and QuadEstimator.fmu fuzzed
(tests/support/ctrl_fuzz.py) in a subprocess: no sequence of calls crashes or hangs them, legal
calls succeed, illegal ones (a NaN or an infinity on any input among them) fail, outputs are
finite. All as built; the controller, the sensors and the estimator also built with
AddressSanitizer and UBSan."""

from __future__ import annotations

import pytest
from ctrl_fuzz import fuzz
from harness import SANITIZERS, sanitizer_runtimes

import quadfmu_build

TABLES = {"QuadController": quadfmu_build.CONTROLLER_TOML,
          "QuadClosedLoop": quadfmu_build.CLOSED_LOOP_TOML,
          "QuadSensors": quadfmu_build.SENSORS_TOML,
          "QuadEstimator": quadfmu_build.ESTIMATOR_TOML}


@pytest.mark.parametrize("model", sorted(TABLES))
def test_no_call_sequence_breaks_the_fmu(request, model):
    fixture = {"QuadController": "controller_fmu_path", "QuadClosedLoop": "closed_loop_fmu_path",
               "QuadSensors": "sensors_fmu_path", "QuadEstimator": "estimator_fmu_path"}
    fuzz(request.getfixturevalue(fixture[model]), 120, TABLES[model])


# Not the closed loop: its C is the controller's core, the glue and the quadcopter's core but
# its binding, and the quadcopter's sanitized build is fuzzed by its own tests (an ASan build
# of the closed loop costs 45 s on the loaded 2-core machine). The sensors and the estimator
# have cores of their own (fmu_src/core/sensors_core.c, ekf_core.c) that nothing else runs.
@pytest.mark.parametrize("model", ["QuadController", "QuadSensors", "QuadEstimator"])
def test_no_call_sequence_trips_the_sanitizers(tmp_path, model):
    runtimes = sanitizer_runtimes()
    fmu = quadfmu_build.build(tmp_path / f"{model}.fmu", model_toml=TABLES[model],
                          extra_cflags=SANITIZERS)
    fuzz(fmu, 120, TABLES[model], env={"LD_PRELOAD": " ".join(runtimes),
                        "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
                        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
