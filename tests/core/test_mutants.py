"""The mutation check: hand-written mutants of the C core, each of which the fast tests kill.

A test suite is judged by the breaks it catches. Each mutant below is a deliberate break of
the physics or the integrator, written as exact text replacements in the sources of
fmu_src/. A mutant is killed when the C core test (tests/c/test_core.c) or the fast FMU tests
(KILL_SUITE, run in a pytest subprocess against the mutant's FMU through QUADFMU_FMU) fail on
it. The unmutated copy, built and run the same way, must pass, or a kill would prove nothing.

When the code a mutant targets moves or changes, test_every_mutant_snippet_occurs_exactly_once
fails and names the mutant: update its snippet to the new code, keeping the break it makes.

How a mutant is built, cheaply: dist/Quadcopter.fmu carries the sources the build compiled
(one flat folder, the generated headers included). Each of its translation units is compiled
once per run to an object (built_once, shared by the workers), with the build's flags; a
mutant copies that folder, breaks one file, recompiles only the units that include it and
links them with the others into the FMU's binary, which replaces the binary in a copy of
dist/Quadcopter.fmu. The core test links the same quad_model.o.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest
from forked import ForkServer
from harness import CORE_FLAGS, CORE_TEST

from quadfmu import fmu as fmu_module

ROOT = Path(__file__).resolve().parents[2]

# The fast FMU tests the mutants run against (a killed mutant stops at its first failure, so
# the quickest files come first).
KILL_SUITE = ("tests/fmu/test_fmu_state.py", "tests/fmu/test_fmu_model_exchange.py",
              "tests/fmu/test_fmu_simulation.py")
# The extension terms' own tests, which the mutants of EXTENSION_MUTANTS run instead: each of
# those breaks one term beyond the paper, which the paper's tests above and test_core.c do
# not exercise.
EXTENSION_SUITE = ("tests/core/test_extension_terms.py",)
# Every mutant (and the unmutated copy) is compiled at -O0, a sixth of -O2's compile time
# for quad_model.c: the same source and, with -ffp-contract=off, the same arithmetic; the
# kill suites compare with closed forms and the reference model to tolerances, not with
# dist/'s binary bit for bit, and the unmutated copy passing them at -O0 shows it.
MUTANT_CFLAGS = ["-O0"]
# The kill suites' pytest: one process (this test is already one worker of the run), without
# the hypothesis plugin (no kill-suite test uses it; its import is half the start-up).
KILL_PYTEST = ["-x", "-q", "-p", "no:cacheprovider", "-p", "no:hypothesispytest", "-n", "0"]
# What the kill suites import, imported once by the process each of their runs is forked
# from (a fresh Python's start-up was half of a mutant's time), and the list of the
# checkout's artefacts the conftest's freshness check reads the tables for.
KILL_SUITE_IMPORTS = ["pytest", "numpy", "fmpy", "quadfmu.model", "fmu_driver",
                      "fmu_me_driver", "quadfmu.fmu:artefact_list"]


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str  # under fmu_src/
    replacements: tuple[tuple[str, str], ...]  # (original, mutated), each original once
    suite: tuple[str, ...] = KILL_SUITE  # the FMU tests that must kill it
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
    return Mutant(name, file, ((original, mutated),), EXTENSION_SUITE, core_test=False)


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
    """The shared build directory: one folder per mutant, side by side."""
    return tmp_path_factory.mktemp("mutants")


def _compiler() -> str:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is required to build the FMU and its tests"
    return cc


def _unit_flags() -> list[str]:
    """The build's flags for one translation unit (quadfmu_build's CFLAGS, its FMI headers),
    compiled alone (-c) and at MUTANT_CFLAGS."""
    build = fmu_module._build_module()
    return [*(f for f in build.CFLAGS if f != "-shared"), *MUTANT_CFLAGS,
            "-isystem", str(build.fmi_headers_dir()), "-I", "."]


def _compile(sources: Path, unit: str, objects: Path) -> Path:
    out = objects / (unit.removesuffix(".c") + ".o")
    subprocess.run([_compiler(), *_unit_flags(), "-c", unit, "-o", str(out)], cwd=sources,
                   check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def unmutated(built_once, fmu_path) -> Path:
    """dist/Quadcopter.fmu unpacked (fmu/), an object of each of its translation units
    (objects/), the files each unit includes (units.json), and test_core.c's object, once
    per run."""
    def make(where: Path) -> None:
        with zipfile.ZipFile(fmu_path) as zf:
            zf.extractall(where / "fmu")
        sources = where / "fmu" / "sources"
        (where / "objects").mkdir()
        build = fmu_module._build_module()
        units = {}
        for unit in build.tables.fmu_sources(build.load_spec()["model"], "2.0"):
            _compile(sources, unit, where / "objects")
            deps = subprocess.run([_compiler(), *_unit_flags(), "-MM", unit], cwd=sources,
                                  check=True, capture_output=True, text=True).stdout
            units[unit] = deps.replace("\\\n", " ").split(":", 1)[1].split()
        (where / "units.json").write_text(json.dumps(units))
        subprocess.run([_compiler(), *CORE_FLAGS, *MUTANT_CFLAGS, "-I", str(sources), "-c",
                        str(CORE_TEST), "-o", str(where / "test_core.o")],
                       check=True, capture_output=True, text=True)

    return built_once("mutants-unmutated", make)


def _build(unmutated: Path, where: Path, mutant: Mutant | None) -> dict[str, Path]:
    """The mutant's sources (the FMU's, one file broken), the objects of its units (the
    unmutated ones but for the units that include the broken file), its FMU (a copy of
    dist/Quadcopter.fmu with the binary linked from those objects) and its core test."""
    sources = where / "sources"
    shutil.copytree(unmutated / "fmu" / "sources", sources)
    units = json.loads((unmutated / "units.json").read_text())
    objects = {unit: unmutated / "objects" / (unit.removesuffix(".c") + ".o") for unit in units}
    if mutant is not None:
        broken = sources / Path(mutant.file).name
        broken.write_text(mutant.apply(broken.read_text(encoding="utf-8")), encoding="utf-8")
        (where / "objects").mkdir()
        for unit, files in units.items():
            if broken.name in files:
                objects[unit] = _compile(sources, unit, where / "objects")
    binary_name = next((unmutated / "fmu" / "binaries" / "linux64").iterdir()).name
    binary = where / binary_name
    subprocess.run([_compiler(), "-shared", *map(str, objects.values()), "-o", str(binary),
                    "-lm"], check=True, capture_output=True, text=True)
    fmu = where / "Quadcopter.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        for path in sorted(p for p in (unmutated / "fmu").rglob("*") if p.is_file()):
            name = path.relative_to(unmutated / "fmu").as_posix()
            replaced = {f"binaries/linux64/{binary_name}": binary}
            if mutant is not None:
                replaced[f"sources/{broken.name}"] = broken
            zf.write(replaced.get(name, path), name)
    core_test = where / "test_core"
    subprocess.run([_compiler(), str(unmutated / "test_core.o"), str(objects["quad_model.c"]),
                    "-o", str(core_test), "-lm"], check=True, capture_output=True, text=True)
    return {"fmu": fmu, "core test": core_test}


def _core_test_fails(built: dict[str, Path]) -> str | None:
    """The C core test linked with the copy's core: its failing checks, or None."""
    out = subprocess.run([str(built["core test"])], capture_output=True, text=True, timeout=60)
    if out.returncode == 0:
        return None
    return "test_core.c: " + "; ".join(
        line for line in out.stdout.splitlines() if line.startswith("FAIL"))


@pytest.fixture(scope="module")
def python():
    with ForkServer(preload=KILL_SUITE_IMPORTS) as server:
        yield server


def _kill_suite_fails(python: ForkServer, built: dict[str, Path],
                      suite: tuple[str, ...]) -> str | None:
    """The fast FMU tests against the copy's FMU: the first failing test, or None."""
    env = {**os.environ, "QUADFMU_FMU": str(built["fmu"])}
    out = python.run(["-m", "pytest", *KILL_PYTEST, *suite], cwd=ROOT, env=env, timeout=600)
    if out.returncode == 0:
        return None
    failed = [line for line in out.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))]
    return "; ".join(failed) or out.stdout[-2000:]


def test_unmutated_copy_passes_the_kill_suite(python, build_dir, unmutated):
    built = _build(unmutated, build_dir / "unmutated", None)
    assert _core_test_fails(built) is None
    assert _kill_suite_fails(python, built, (*KILL_SUITE, *EXTENSION_SUITE)) is None


@pytest.mark.parametrize("mutant", MUTANTS, ids=IDS)
def test_mutant_is_killed(python, build_dir, unmutated, mutant):
    built = _build(unmutated, build_dir / mutant.name.replace(" ", "-").replace(",", ""),
                   mutant)
    killed_by = (mutant.core_test and _core_test_fails(built)) or \
        _kill_suite_fails(python, built, mutant.suite)
    assert killed_by, (f"mutant {mutant.name!r} survived test_core.c and "
                       f"{', '.join(mutant.suite)}")
