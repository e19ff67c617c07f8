"""The mutation check: hand-written mutants of the C core, each of which the fast tests kill.

A test suite is judged by the breaks it catches. Each mutant below is a deliberate break of
the physics or the integrator, written as exact text replacements in the sources of
fmu_src/. A mutant is killed when the C core test (tests/c/test_core.c) or the fast FMU tests
(KILL_SUITE, run in a pytest subprocess against the mutant's FMU through QUADFMU_FMU) fail on
it. The unmutated copy, built and run the same way, must pass, or a kill would prove nothing.

When the code a mutant targets moves or changes, test_every_mutant_snippet_occurs_exactly_once
fails and names the mutant: update its snippet to the new code, keeping the break it makes.
All copies share one build directory; only the mutated file differs between them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from harness import build_core_test

ROOT = Path(__file__).resolve().parents[2]

# What build_fmu.py reads besides fmu_src/ (its ROOT is the copy's top level): the parameter
# sets and helpers of the package, the conventions it puts in the FMU's documentation.
BUILD_INPUTS = ("build_fmu.py", "quadfmu_build", "quadfmu", "docs/conventions.md")

# The fast FMU tests the mutants run against (about 7 s in all on an idle machine; a killed
# mutant stops at its first failure, so the quickest files come first).
KILL_SUITE = ("tests/fmu/test_fmu_state.py", "tests/fmu/test_fmu_model_exchange.py",
              "tests/fmu/test_fmu_simulation.py")
# The extension terms' own tests (about 4 s on an idle machine), which the mutants of
# EXTENSION_MUTANTS run instead: each of those breaks one term beyond the paper, which the
# paper's tests above and test_core.c do not exercise. Their FMUs are built at -O0 (a third
# of the compile time): the same source and, with -ffp-contract=off, the same arithmetic,
# and the tests compare with closed forms to 1e-12, not bit for bit.
EXTENSION_SUITE = ("tests/core/test_extension_terms.py",)
EXTENSION_CFLAGS = "-O0"



@dataclass(frozen=True)
class Mutant:
    name: str
    file: str  # under fmu_src/
    replacements: tuple[tuple[str, str], ...]  # (original, mutated), each original once
    suite: tuple[str, ...] = KILL_SUITE  # the FMU tests that must kill it
    cflags: str = ""  # added to the FMU build's flags
    core_test: bool = True  # whether test_core.c is tried first

    def apply(self, text: str) -> str:
        for original, mutated in self.replacements:
            text = text.replace(original, mutated)
        return text


MUTANTS = [
    Mutant("gyroscopic term's sign flipped", "core/quad_physics.h", (
        ("r - h * inv->Ixx) + u->U2 * inv->Ixx;", "r + h * inv->Ixx) + u->U2 * inv->Ixx;"),
        ("r + h * inv->Iyy) + u->U3 * inv->Iyy;", "r - h * inv->Iyy) + u->U3 * inv->Iyy;"),
    )),
    Mutant("Euler's inertia ratio of the roll row reversed", "core/quad_physics_base.h", (
        ("inv->ratio_p = phys_capped((par->Iyy - par->Izz)",
         "inv->ratio_p = phys_capped((par->Izz - par->Iyy)"),
    )),
    Mutant("RK4 weights 1, 3, 3, 1", "core/quad_physics.h", (
        ("* (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])", "* (k1[i] + 3.0 * (k2[i] + k3[i]) + k4[i])"),
    )),
    Mutant("the quaternion's half steps not halved", "core/quad_physics.h", (
        ("hq2 = 0.5 * h2,", "hq2 = h2,"),
    )),
    Mutant("U2 and U3 swapped", "core/quad_physics_base.h", (
        ("out->U2 = par->b * par->l * (w2[3] - w2[1]);",
         "out->U2 = par->b * par->l * (w2[2] - w2[0]);"),
        ("out->U3 = par->b * par->l * (w2[2] - w2[0]);",
         "out->U3 = par->b * par->l * (w2[3] - w2[1]);"),
    )),
    Mutant("gravity's sign flipped", "core/quad_physics.h", (
        ("dx[QUAD_V3] = R[8] * a_thrust - par->g;", "dx[QUAD_V3] = R[8] * a_thrust + par->g;"),
        ("- par->g * R[6];", "+ par->g * R[6];"),
        ("- par->g * R[7];", "+ par->g * R[7];"),
        ("- par->g * R[8] + a_thrust;", "+ par->g * R[8] + a_thrust;"),
    )),
    Mutant("quaternion normalisation leaves qz out", "core/quad_physics.h", (
        ("for (i = QUAD_QW; i <= QUAD_QZ; ++i) x[i] *= s;",
         "for (i = QUAD_QW; i < QUAD_QZ; ++i) x[i] *= s;"),
    )),
    Mutant("one sub-step too many", "core/quad_physics.h", (
        ("return n < 1.0 ? 1 : (long)n;", "return n < 1.0 ? 1 : (long)n + 1;"),
    )),
]



def _extension(name: str, original: str, mutated: str,
               file: str = "core/quad_physics.h") -> Mutant:
    return Mutant(name, file, ((original, mutated),), EXTENSION_SUITE,
                  EXTENSION_CFLAGS, core_test=False)


# One break of sign or axis of each extension term of quad_physics.h (issue 23).
EXTENSION_MUTANTS = [
    _extension("rotor lag runs away from the command",
               "(u->n_cmd[i] - x[QUAD_N1 + i]) * inv->tau_rotor",
               "(x[QUAD_N1 + i] - u->n_cmd[i]) * inv->tau_rotor"),
    _extension("upper rotor limit clips to the lower",
               "if (EXTENDED && n > par->n_max) n = par->n_max;",
               "if (EXTENDED && n > par->n_max) n = par->n_min;", "core/quad_physics_base.h"),
    _extension("X frame's roll torque from the front rotors",
               "out->U2 = arm * ((w2[0] + w2[3]) - (w2[1] + w2[2]));",
               "out->U2 = arm * ((w2[0] + w2[1]) - (w2[3] + w2[2]));", "core/quad_physics_base.h"),
    _extension("drag's Y row fed the X air speed",
               "F[i] = (u->F_E[i] - c * v_rel[i]) * inv->m;",
               "F[i] = (u->F_E[i] - c * v_rel[i == 1 ? 0 : i]) * inv->m;"),
    _extension("quadratic drag on the squared speed",
               "const double c = par->drag_lin + par->drag_quad * speed;",
               "const double c = par->drag_lin + par->drag_quad * speed * speed;"),
    _extension("body-frame drag and force through R, not R^T",
               "dx[QUAD_V1 + i] += R[i] * F[0] + R[3 + i] * F[1] + R[6 + i] * F[2];",
               "dx[QUAD_V1 + i] += R[3 * i] * F[0] + R[3 * i + 1] * F[1] "
               "+ R[3 * i + 2] * F[2];"),
    _extension("wind's sign flipped on Y",
               "v_E[1] - u->wind_E[1]", "v_E[1] + u->wind_E[1]"),
    _extension("external force's sign flipped",
               "F[i] = (u->F_E[i] - c * v_rel[i]) * inv->m;",
               "F[i] = (-u->F_E[i] - c * v_rel[i]) * inv->m;"),
    _extension("rotational drag of the pitch row fed the roll rate",
               "dx[QUAD_Q] += (u->M_B[1] - par->drag_rot * q) * inv->Iyy;",
               "dx[QUAD_Q] += (u->M_B[1] - par->drag_rot * p) * inv->Iyy;"),
    _extension("external yaw torque over Ixx",
               "dx[QUAD_R] += (u->M_B[2] - par->drag_rot * r) * inv->Izz;",
               "dx[QUAD_R] += (u->M_B[2] - par->drag_rot * r) * inv->Ixx;"),
    _extension("rotational drag's sign flipped on roll",
               "dx[QUAD_P] += (u->M_B[0] - par->drag_rot * p) * inv->Ixx;",
               "dx[QUAD_P] += (u->M_B[0] + par->drag_rot * p) * inv->Ixx;"),
    _extension("ground effect's sign flipped",
               "return 1.0 / (1.0 - k * k);", "return 1.0 / (1.0 + k * k);"),
    _extension("ground effect held from r/4, not r/2",
               "if (Z < 0.5 * r) Z = 0.5 * r;", "if (Z < 0.25 * r) Z = 0.25 * r;"),
    _extension("ground effect at the height X, not Z",
               "phys_ground_effect_of(par->ground_effect_radius, x[QUAD_Z]);",
               "phys_ground_effect_of(par->ground_effect_radius, x[QUAD_X]);"),
    _extension("motors' reaction torque on yaw with its sign flipped",
               "dx[QUAD_R] -= par->Jtp * (w_dot[0]", "dx[QUAD_R] += par->Jtp * (w_dot[0]"),
    _extension("battery drain's sign flipped",
               "-e.I / (3.6 * par->capacity)", "e.I / (3.6 * par->capacity)"),
    _extension("pack's internal drop raises the voltage",
               "e->V = (e->E + par->R_batt * (s1 / par->R_m - par->i_avionics)) /",
               "e->V = (e->E - par->R_batt * (s1 / par->R_m - par->i_avionics)) /",
               "core/quad_physics_motors.h"),
    _extension("motor torque without the no-load current",
               "e->torque[k] = (e->i[k] - par->i_0) / kv;", "e->torque[k] = e->i[k] / kv;",
               "core/quad_physics_motors.h"),
    _extension("motor 2 driven by throttle 3",
               "e->i[k] = (u->throttle[k] * e->V - emf[k]) / par->R_m;",
               "e->i[k] = (u->throttle[k == 1 ? 2 : k] * e->V - emf[k]) / par->R_m;",
               "core/quad_physics_motors.h"),
]
MUTANTS += EXTENSION_MUTANTS

IDS = [m.name for m in MUTANTS]


@pytest.mark.parametrize("mutant", MUTANTS, ids=IDS)
def test_every_mutant_snippet_occurs_exactly_once(mutant):
    text = (ROOT / "fmu_src" / mutant.file).read_text(encoding="utf-8")
    for original, mutated in mutant.replacements:
        assert original != mutated, mutant.name
        assert text.count(original) == 1, (
            f"mutant {mutant.name!r}: fmu_src/{mutant.file} holds {original!r} "
            f"{text.count(original)} times, not once; the code moved: update this mutant "
            "in tests/core/test_mutants.py to make the same break in the new code")


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    """The shared build directory: one copy of the build inputs per mutant, side by side."""
    return tmp_path_factory.mktemp("mutants")


def _copy_tree(dest: Path, mutant: Mutant | None) -> Path:
    shutil.copytree(ROOT / "fmu_src", dest / "fmu_src")
    for name in BUILD_INPUTS:
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, dest / name,
                            ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copyfile(ROOT / name, dest / name)
    if mutant is not None:
        path = dest / "fmu_src" / mutant.file
        path.write_text(mutant.apply(path.read_text(encoding="utf-8")), encoding="utf-8")
    return dest


def _core_test_fails(tree: Path) -> str | None:
    """The C core test built from the copy's sources: its failing checks, or None."""
    exe = build_core_test(tree / "test_core", tree / "fmu_src")
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    if out.returncode == 0:
        return None
    return "test_core.c: " + "; ".join(
        line for line in out.stdout.splitlines() if line.startswith("FAIL"))


def _kill_suite_fails(tree: Path, suite: tuple[str, ...] = KILL_SUITE,
                      cflags: str = "") -> str | None:
    """The fast FMU tests against the copy's FMU: the first failing test, or None."""
    fmu = tree / f"Quadcopter{cflags}.fmu"
    subprocess.run([sys.executable, str(tree / "build_fmu.py"), "--output", str(fmu),
                    "--no-batch", f"--extra-cflags={cflags}"],
                   check=True, capture_output=True, text=True)
    env = {**os.environ, "QUADFMU_FMU": str(fmu)}
    out = subprocess.run(  # -n 0: one process, as this test is already one worker of the run
        [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-n", "0",
         *suite],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    if out.returncode == 0:
        return None
    failed = [line for line in out.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))]
    return "; ".join(failed) or out.stdout[-2000:]


def test_unmutated_copy_passes_the_kill_suite(build_dir):
    tree = _copy_tree(build_dir / "unmutated", None)
    assert _core_test_fails(tree) is None
    assert _kill_suite_fails(tree, (*KILL_SUITE, *EXTENSION_SUITE)) is None
    assert _kill_suite_fails(tree, EXTENSION_SUITE, EXTENSION_CFLAGS) is None


@pytest.mark.parametrize("mutant", MUTANTS, ids=IDS)
def test_mutant_is_killed(build_dir, mutant):
    tree = _copy_tree(build_dir / mutant.name.replace(" ", "-").replace(",", ""), mutant)
    killed_by = (mutant.core_test and _core_test_fails(tree)) or \
        _kill_suite_fails(tree, mutant.suite, mutant.cflags)
    assert killed_by, (f"mutant {mutant.name!r} survived test_core.c and "
                       f"{', '.join(mutant.suite)}")
