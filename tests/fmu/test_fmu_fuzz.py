"""Fuzzing the fmi2 and fmi3 call sequences (tests/support/fmu_fuzz.py, either version) in a
subprocess: no sequence of calls crashes or hangs the FMU, legal calls succeed and illegal ones
return fmi2Error or fmi3Error. Once against each FMU as built, once against the build with
AddressSanitizer and UBSan."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from fmpy import read_model_description
from harness import SANITIZERS, sanitizer_runtimes

from quadfmu import fmu as fmu_module

FUZZ = Path(__file__).parents[1] / "support" / "fmu_fuzz.py"  # either version
# Enough to reach every function in every phase of both interfaces many times (the run
# prints the count of legal and illegal calls per function); QUADFMU_FUZZ_EXAMPLES raises it.
EXAMPLES = int(os.environ.get("QUADFMU_FUZZ_EXAMPLES", "500"))
# As for fmi2: every function in every phase of both interfaces many times (the run prints
# the counts), with fewer sequences since one FMI 3.0 run also covers the shared glue.
EXAMPLES3 = int(os.environ.get("QUADFMU_FUZZ3_EXAMPLES", "200"))

# Functions each run must have called legally more than 10 times: the sequences went deep,
# stepping, integrating and terminating, rather than failing early every time.
DEEP = {"fmi2": ("fmi2DoStep", "fmi2SetContinuousStates", "fmi2GetDerivatives",
                 "fmi2ExitInitializationMode", "fmi2Terminate"),
        "fmi3": ("fmi3DoStep", "fmi3SetContinuousStates", "fmi3GetContinuousStateDerivatives",
                 "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3UpdateDiscreteStates")}
# What FMI 3.0 adds: the intermediate updates read outputs and returned early.
FEATURES = {"fmi2": (), "fmi3": ("intermediate reads", "early returns")}


def fuzz(fmu_path, examples, env=None):
    """Runs the fuzzer, checks that it ran `examples` sequences without a crash and went
    deep (DEEP, FEATURES), and returns the count of legal calls per function."""
    fmi = "fmi3" if read_model_description(str(fmu_path)).fmiVersion.startswith("3") else "fmi2"
    out = subprocess.run([sys.executable, str(FUZZ), str(fmu_path), str(examples)],
                         capture_output=True, text=True, timeout=600, cwd=FUZZ.parent,
                         env={**os.environ, **(env or {})})
    # A negative return code is a signal (a crash); hypothesis prints the failing sequence.
    assert out.returncode == 0, f"exit {out.returncode}:\n{out.stdout[-3000:]}{out.stderr[-5000:]}"
    found = re.search(rf"examples: (\d+), {fmi} calls: (\d+)", out.stdout)
    assert found and int(found.group(1)) >= examples, out.stdout[-2000:]
    legal = {name: int(n) for name, n in
             re.findall(rf"^({fmi}\w+): (\d+) legal", out.stdout, re.M)}
    for name in DEEP[fmi]:
        assert legal.get(name, 0) > 10, (name, legal.get(name), out.stdout[-2000:])
    for feature in FEATURES[fmi]:
        count = re.search(rf"^{feature}: (\d+)", out.stdout, re.M)
        assert count and int(count.group(1)) > 10, (feature, out.stdout[-2000:])
    return legal


SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
                 "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}


def test_no_call_sequence_breaks_the_fmu(fmu_path):
    fuzz(fmu_path, EXAMPLES)


def test_no_call_sequence_trips_the_sanitizers(sanitized_fmu_path):
    runtimes = sanitizer_runtimes()
    fuzz(sanitized_fmu_path, EXAMPLES, env={"LD_PRELOAD": " ".join(runtimes), **SANITIZER_ENV})


def test_no_fmi3_call_sequence_breaks_the_fmu(fmu3_path):
    fuzz(fmu3_path, EXAMPLES3)


def test_no_fmi3_call_sequence_trips_the_sanitizers(tmp_path):
    runtimes = sanitizer_runtimes()
    sanitized = fmu_module.build(tmp_path / "Quadcopter.fmu", extra_cflags=SANITIZERS,
                                 fmi_version="3.0")
    fuzz(sanitized, EXAMPLES3, env={"LD_PRELOAD": " ".join(runtimes), **SANITIZER_ENV})
