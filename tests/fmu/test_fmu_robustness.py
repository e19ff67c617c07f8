"""The FMU under the memory checkers, over long runs, and for determinism.

- valgrind's memcheck over a whole life cycle (tests/c/fmu_harness.c): no error, no leak.
- The core and the glue built with AddressSanitizer and UndefinedBehaviorSanitizer: the same
  life cycle, and the FMU tests themselves (state, bad input, Model Exchange) in a Python
  host with the sanitizer runtimes preloaded.
- An hour of hover at the 1 ms internal step; angular momentum of a torque-free flight; the
  same results bit for bit across processes and instances.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fmu_driver import Slave
from harness import (
    assert_harness_passed,
    build_host_harness,
    extract_binary,
    harness_args,
    require,
    run,
    sanitizer_runtimes,
)

ROOT = Path(__file__).resolve().parents[2]
POSE = ["X", "Y", "Z", "phi", "theta", "psi"]


# ---- valgrind -------------------------------------------------------------------------------


def test_valgrind_finds_no_error_and_no_leak_in_a_full_life_cycle(fmu_path, tmp_path):
    valgrind = shutil.which("valgrind")
    require(valgrind is not None, "valgrind", "apt-get install valgrind")
    harness = build_host_harness(tmp_path / "fmu_harness")
    binary = extract_binary(fmu_path, "linux64", tmp_path)
    out = run([valgrind, "--error-exitcode=99", "--leak-check=full",
               "--errors-for-leak-kinds=all", "--show-leak-kinds=all",
               str(harness), str(binary), *harness_args(fmu_path, 2)])
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    assert_harness_passed(out.stdout)
    assert "ERROR SUMMARY: 0 errors" in out.stderr
    assert "All heap blocks were freed -- no leaks are possible" in out.stderr


# ---- sanitizers -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sanitized_fmu(sanitized_fmu_path):
    """The FMU with the core and the glue built with ASan and UBSan; any report aborts."""
    return sanitized_fmu_path


SANITIZER_ENV = {
    "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1:detect_stack_use_after_return=1",
    "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
}


def test_sanitizers_find_nothing_in_a_full_life_cycle(sanitized_fmu, tmp_path):
    harness = build_host_harness(tmp_path / "fmu_harness", sanitize=True)
    binary = extract_binary(sanitized_fmu, "linux64", tmp_path)
    out = run([str(harness), str(binary), *harness_args(sanitized_fmu, 2)],
              env=SANITIZER_ENV)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    assert_harness_passed(out.stdout)
    assert "runtime error" not in out.stderr and "AddressSanitizer" not in out.stderr


def test_sanitized_binary_is_instrumented(sanitized_fmu, tmp_path):
    from binary_formats import read_elf

    elf = read_elf(extract_binary(sanitized_fmu, "linux64", tmp_path).read_bytes())
    # The checks above mean something only if the code under test carries the checks.
    assert any("asan" in lib for lib in elf.needed) and any("ubsan" in lib for lib in elf.needed)


def test_fmu_tests_pass_against_the_sanitized_build(sanitized_fmu):
    runtimes = sanitizer_runtimes()
    env = {**SANITIZER_ENV, "LD_PRELOAD": " ".join(runtimes),
           # The Python interpreter's own allocations are not the FMU's: no leak report.
           "ASAN_OPTIONS": SANITIZER_ENV["ASAN_OPTIONS"].replace("detect_leaks=1",
                                                                 "detect_leaks=0"),
           "QUADFMU_FMU": str(sanitized_fmu)}
    tests = ["tests/fmu/test_fmu_state.py", "tests/fmu/test_fmu_bad_input.py",
             "tests/fmu/test_fmu_model_exchange.py"]
    # -n 0: one process, as this test is already one worker of the run.
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "-n", "0", *tests], capture_output=True, text=True, timeout=600, cwd=ROOT,
                         env={**os.environ, **env})
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
    assert " passed" in out.stdout and "failed" not in out.stdout


# ---- long runs ------------------------------------------------------------------------------


def test_an_hour_of_hover_at_the_1_ms_step_neither_drifts_nor_fails(fmu_path, record_property):
    s = Slave(fmu_path).initialize(Z=10.0)
    start = time.perf_counter()
    s.step(3600.0)  # one doStep: 3.6 million RK4 sub-steps of 1 ms
    seconds = time.perf_counter() - start
    record_property("hour_of_hover_seconds", seconds)
    values = s.getn(POSE + ["Xdot", "Ydot", "Zdot", "p", "q", "r"])
    s.free()
    assert all(math.isfinite(v) for v in values)
    # The paper set hovers exactly (m g = 4 b w^2 to the last bit at 3760 rpm), so every
    # derivative is zero and RK4 adds nothing: the pose holds to rounding, 1e-9 leaves room.
    assert abs(values[2] - 10.0) < 1e-9
    assert max(abs(v) for i, v in enumerate(values) if i != 2) < 1e-9


def test_an_hour_of_flight_at_the_1_ms_step_keeps_a_unit_quaternion(fmu_path):
    # A slow, steady turn and climb: an hour of sub-stepping through every attitude.
    s = Slave(fmu_path).initialize(n1=3761.0, n2=3759.5, n3=3761.0, n4=3759.5, p=0.05, q=0.02)
    s.step(3600.0)
    quat = s.getn(["qw", "qx", "qy", "qz"])
    values = s.getn(POSE + ["Xdot", "Ydot", "Zdot", "p", "q", "r"])
    s.free()
    assert all(math.isfinite(v) for v in values + quat)
    # RK4 renormalises after every sub-step: |q| = 1 to rounding.
    assert abs(math.fsum(c * c for c in quat) - 1) < 1e-14


@pytest.mark.parametrize("formulation", [1, 2])
def test_an_hour_of_climb_cruise_and_yaw_spin_at_the_1_ms_step_follows_the_closed_form(
        fmu_path, formulation):
    # Hover is a fixed point where any integrator is exact; this hour moves. Equal rotor
    # speeds a little above hover: U2 = U3 = U4 = 0 and Omega = 0, so the vehicle stays
    # level, climbs at the constant a = U1/m - g (eq. 24's third row), cruises at its
    # initial Xdot and spins at its initial r. In the body formulation v_B turns against
    # the yaw (-omega_B x v_B) and R v_B must stay (Xdot, 0, 0).
    n, xdot, r, hour = 3761.0, 1.0, 0.5, 3600.0
    s = Slave(fmu_path).initialize(n1=n, n2=n, n3=n, n4=n, Xdot=xdot, r=r,
                                   formulation=formulation)
    m, g, b = s.getn(["m", "g", "b"])
    a = 4 * b * (n * math.pi / 30) ** 2 / m - g
    s.step(hour)
    X, Y, Z, phi, theta, psi, Xd, Yd, Zd, p, q, r_end = s.getn(
        POSE + ["Xdot", "Ydot", "Zdot", "p", "q", "r"])
    s.free()
    # RK4 is exact on the climb's polynomial and its rotation error per 1 ms step is
    # (r h)^5 / 120 ~ 3e-19 rad: what remains is the rounding of 3.6 million sub-steps,
    # seen at 8e-11 relative in X, 2e-11 in Z, 2e-13 rad in psi (of 1800 rad) and 1.3e-9 m
    # in Y (of 3600 m flown). 1e-9 relative leaves ten times that; RK4 weighted 1, 3, 3, 1
    # climbs a third too high.
    assert Z == pytest.approx(0.5 * a * hour**2, rel=1e-9) and Z > 3e4
    assert Zd == pytest.approx(a * hour, rel=1e-9)
    assert X == pytest.approx(xdot * hour, rel=1e-9) and Xd == pytest.approx(xdot, rel=1e-9)
    assert abs((psi - r * hour + math.pi) % (2 * math.pi) - math.pi) < 1e-9 * r * hour
    assert abs(Y) < 1e-9 * X and abs(Yd) < 1e-9 * Xd
    assert r_end == r
    # Level: nothing rolls or pitches it, and exactly nothing does (seen: 0.0).
    assert max(abs(v) for v in (phi, theta, p, q)) < 1e-12


def angular_momentum_E(s, inertia):
    """L_E = R I omega_B, from the FMU's outputs (R from the quaternion outputs, eq. 7)."""
    w, x, y, z = s.getn(["qw", "qx", "qy", "qz"])
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return R @ (np.diag(inertia) @ np.array(s.getn(["p", "q", "r"])))


@pytest.mark.parametrize("formulation", [1, 2])
def test_angular_momentum_of_a_torque_free_flight_is_conserved(fmu_path, formulation):
    # No gravity, no thrust and no rotor torques (b = 0, equal rpm: U1..U4 = 0 and the
    # gyroscopic residual is 0): a free asymmetric rigid body tumbling about all axes.
    inertia = (0.015, 0.021, 0.03)
    s = Slave(fmu_path).initialize(g=0.0, b=0.0, Ixx=inertia[0], Iyy=inertia[1],
                                   Izz=inertia[2], p=1.0, q=-0.7, r=0.5,
                                   formulation=formulation)
    L0 = angular_momentum_E(s, inertia)
    worst = 0.0
    for k in range(360):  # an hour, checked every 10 s
        s.step(10.0, k * 10.0)
        worst = max(worst, np.linalg.norm(angular_momentum_E(s, inertia) - L0))
    s.free()
    # RK4 at 1 ms on rates of ~1 rad/s errs by ~1e-18 relative per step; seen: 3e-12 over
    # the hour (rounding, not truncation, dominates), so 1e-9 is the bar with room.
    assert worst / np.linalg.norm(L0) < 1e-9, worst / np.linalg.norm(L0)


# ---- determinism ----------------------------------------------------------------------------

DETERMINISM = """
import hashlib, struct, sys
sys.path.insert(0, {tests!r})
from fmu_driver import Slave
import numpy as np
rng = np.random.default_rng(5)
levels = 3760 + rng.uniform(-20, 20, size=(40, 4))
s = Slave({fmu!r}).initialize(formulation={formulation}, Z=1.0, p=0.2)
rows = s.run(10.0, 0.01, {names!r}, lambda k: levels[k // 25])
h = hashlib.sha256()
for name in {names!r}:
    h.update(struct.pack("<%dd" % len(rows[name]), *rows[name]))
print(h.hexdigest())
"""


@pytest.mark.parametrize("formulation", [1, 2])
def test_results_are_bit_identical_across_processes_and_instances(fmu_path, formulation):
    names = POSE + ["Xdot", "Ydot", "Zdot", "p", "q", "r", "qw", "qx", "qy", "qz"]
    code = DETERMINISM.format(tests=str(ROOT / "tests" / "support"), fmu=str(fmu_path),
                              formulation=formulation, names=names)
    digests = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True, timeout=120).stdout.strip() for _ in range(2)}
    # And in this process, with two more instances alive and stepping in between.
    rng = np.random.default_rng(5)
    levels = 3760 + rng.uniform(-20, 20, size=(40, 4))
    other = Slave(fmu_path, instance_name="noise").initialize(n1=3000.0)
    s = Slave(fmu_path, instance_name="again").initialize(formulation=formulation, Z=1.0,
                                                           p=0.2)

    def rpm(k):
        other.step(0.01)
        return levels[k // 25]

    rows = s.run(10.0, 0.01, names, rpm)
    h = hashlib.sha256()
    for name in names:
        h.update(np.asarray(rows[name], dtype="<f8").tobytes())
    digests.add(h.hexdigest())
    s.free()
    other.free()
    assert len(digests) == 1, digests
