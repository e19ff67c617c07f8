"""QuadController.fmu, QuadClosedLoop.fmu and QuadSensors.fmu fuzzed (tests/ctrl_fuzz.py) in
a subprocess: no sequence of calls crashes or hangs them, legal calls succeed, illegal ones
fail, outputs are finite. All as built; the controller also built with AddressSanitizer and
UBSan."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from harness import SANITIZERS, sanitizer_runtimes

import fmu_build

FUZZ = Path(__file__).with_name("ctrl_fuzz.py")
TABLES = {"QuadController": fmu_build.CONTROLLER_TOML,
          "QuadClosedLoop": fmu_build.CLOSED_LOOP_TOML,
          "QuadSensors": fmu_build.SENSORS_TOML}


def fuzz(fmu_path, examples, table, env=None):
    out = subprocess.run([sys.executable, str(FUZZ), str(fmu_path), str(examples), str(table)],
                         capture_output=True, text=True, timeout=600, cwd=FUZZ.parent,
                         env={**os.environ, **(env or {})})
    # A negative return code is a signal (a crash); hypothesis prints the failing sequence.
    assert out.returncode == 0, f"exit {out.returncode}:\n{out.stdout[-3000:]}{out.stderr[-5000:]}"
    assert f"examples: {examples}" in out.stdout
    legal = {name: int(n) for name, n in re.findall(r"^(fmi2[\w ]+): (\d+) legal", out.stdout,
                                                    re.M)}
    # The sequences went deep: initialised, stepped, read, saved states, terminated (each in
    # more than one example in 25 on average; a fuzzer stuck before initialisation reaches none).
    for name in ("fmi2 exit", "fmi2DoStep", "fmi2GetReal", "fmi2getFMUstate", "fmi2 terminate"):
        assert legal.get(name, 0) > examples // 25, (name, legal)
    return legal


@pytest.mark.parametrize("model", sorted(TABLES))
def test_no_call_sequence_breaks_the_fmu(request, model):
    fixture = {"QuadController": "controller_fmu_path", "QuadClosedLoop": "closed_loop_fmu_path",
               "QuadSensors": "sensors_fmu_path"}
    fuzz(request.getfixturevalue(fixture[model]), 120, TABLES[model])


# The controller FMU only: its core and the glue are all the C of the closed loop but its
# binding and the quadcopter's core, whose sanitized build the quadcopter's tests fuzz (an
# ASan build of the closed loop costs 45 s on the loaded 2-core machine).
@pytest.mark.parametrize("model", ["QuadController"])
def test_no_call_sequence_trips_the_sanitizers(tmp_path, model):
    runtimes = sanitizer_runtimes()
    fmu = fmu_build.build(tmp_path / f"{model}.fmu", model_toml=TABLES[model],
                          extra_cflags=SANITIZERS)
    fuzz(fmu, 120, TABLES[model], env={"LD_PRELOAD": " ".join(runtimes),
                        "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
                        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
