"""Eight instances of each FMU, FMI 2.0 and 3.0, co-simulation and Model Exchange, interleaved
in one thread and run in eight threads (tests/c/threads_harness.c): each must fly its own
flight bit for bit, and valgrind's helgrind must see no two threads touch the same memory
unordered. What instances may not share, and what catches it (each checked by breaking the
glue on purpose, docs/fmu-robustness.md):

- an "outputs up to date" flag: the lockstep phase, every time, in every FMU;
- a static buffer in doStep or in the Model Exchange calls: helgrind, every time (it needs no
  overlap of the calls, only two threads writing the buffer without an order between them);
  the plain threads phase too when the calls meet inside it, which a busy machine makes
  rare for the controller's short calls.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from fmu_any import unpacked
from harness import C_FLAGS, assert_harness_passed, fmi_headers, require, run

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "tests" / "c" / "threads_harness.c"
CASES = [("fmu_path", "cs"), ("fmu_path", "me"), ("fmu3_path", "cs"), ("fmu3_path", "me"),
         ("controller_fmu_path", "cs"), ("controller_fmu3_path", "cs"),
         ("closed_loop_fmu_path", "cs"), ("sensors_fmu_path", "cs"), ("sensors_fmu3_path", "cs"),
         ("estimator_fmu_path", "cs"), ("estimator_fmu3_path", "cs")]


@pytest.fixture(scope="module")
def harnesses(tmp_path_factory):
    out = tmp_path_factory.mktemp("threads")
    built = {}
    for version, define in (("2.0", []), ("3.0", ["-DFMI3"])):
        exe = out / f"threads_harness_{version[0]}"
        subprocess.run(["cc", *C_FLAGS, *define, "-isystem", str(fmi_headers()), str(SOURCE),
                        "-o", str(exe), "-ldl", "-lm", "-lpthread"], check=True,
                       capture_output=True, text=True)
        built[version] = exe
    return built


def harness_command(exe, fmu_path, interface):
    md, unzipdir = unpacked(str(fmu_path))
    fmi3 = md.fmiVersion.startswith("3")
    desc = md.modelExchange if interface == "me" else md.coSimulation
    platform = "x86_64-linux" if fmi3 else "linux64"
    binary = Path(unzipdir) / "binaries" / platform / f"{desc.modelIdentifier}.so"
    resources = Path(unzipdir) / "resources"
    inputs = []
    for v in md.modelVariables:
        if v.causality == "input" and v.type in ("Real", "Float64"):
            base = float(v.start or 0.0)
            # psi_ref re-designs the controller's LQR gain (milliseconds): held.
            amplitude = 0.0 if v.name == "psi_ref" else 0.01 * max(1.0, abs(base))
            if v.min is not None and base - amplitude < float(v.min):
                base = float(v.min) + amplitude
            if v.max is not None and base + amplitude > float(v.max):  # gps_enabled <= 1
                base = float(v.max) - amplitude
            inputs.append(f"{v.valueReference}:{base!r}:{amplitude!r}")
    outputs = [str(v.valueReference) for v in md.modelVariables
               if v.causality == "output" and v.type in ("Real", "Float64")]
    return [str(exe), str(binary), md.guid if not fmi3 else md.instantiationToken,
            f"{resources}/" if fmi3 else resources.as_uri(), interface,
            str(md.numberOfContinuousStates or 0), "0.01", ",".join(inputs), ",".join(outputs)]


@pytest.mark.parametrize("fixture, interface", CASES)
def test_instances_share_nothing_interleaved_or_in_threads(request, harnesses, fixture,
                                                           interface):
    path = request.getfixturevalue(fixture)
    md, _ = unpacked(str(path))
    exe = harnesses["3.0" if md.fmiVersion.startswith("3") else "2.0"]
    command = harness_command(exe, path, interface)
    out = run(command, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert_harness_passed(out.stdout)
    require(shutil.which("valgrind") is not None, "valgrind", "apt-get install valgrind")
    # Three iterations in each of eight threads, once: enough for every call to run in two
    # threads; helgrind's report does not depend on how they were scheduled.
    out = run(["valgrind", "--tool=helgrind", "--error-exitcode=9", "-q", *command, "3", "1"],
              timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert_harness_passed(out.stdout)
