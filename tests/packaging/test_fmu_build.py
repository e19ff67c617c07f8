"""The build package quadfmu_build: one module identity, no import of quadfmu, and the controller's
defaults in its table kept equal to quadfmu.control's."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import quadfmu_build
from quadfmu import fmu as fmu_module
from quadfmu.control import fmu_parameter_defaults

ROOT = Path(__file__).resolve().parents[2]


def test_quadfmu_and_the_tests_share_one_build_module_and_one_build_error():
    """quadfmu.fmu loads the build as the tests and setup.py do, by its name: an error the
    build raises is the one class an importer catches (two loads gave two classes)."""
    assert fmu_module._build_module() is quadfmu_build
    build = quadfmu_build
    assert build.tables.BuildError is build.BuildError is build.errors.BuildError


def test_no_module_of_the_build_imports_quadfmu():
    """Read off the source, every import statement of quadfmu_build/ and build_fmu.py's build
    part: the dependency runs one way (the package calls the build)."""
    for path in sorted((ROOT / "quadfmu_build").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([alias.name for alias in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n == "quadfmu" or n.startswith("quadfmu.") for n in names), path


def test_every_table_renders_with_quadfmu_unimportable():
    """What the build derives from every table (start values resolved, headers, both model
    descriptions) with quadfmu made unimportable in a fresh interpreter: the build no longer
    reaches into quadfmu.control for the controller's defaults."""
    script = (
        "import sys; sys.modules['quadfmu'] = None\n"
        "import quadfmu_build\n"
        "for table in quadfmu_build.model_tables():\n"
        "    spec = quadfmu_build.load_spec(table)\n"
        "    quadfmu_build.render_header(spec, '{0}')\n"
        "    quadfmu_build.render_model_description(spec, '{0}')\n"
        "    quadfmu_build.render_model_description_fmi3(spec, '{0}')\n"
        "    print(spec['model']['model_identifier'])\n"
    )
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                         text=True, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert out.returncode == 0, out.stderr
    assert set(out.stdout.split()) == {"Quadcopter", "QuadController", "QuadClosedLoop",
                                       "QuadSensors", "QuadEstimator"}


def test_the_controller_table_holds_quadfmu_controls_defaults():
    """controller.toml carries the gains, weights and limits as numbers (the build imports no
    quadfmu); recomputed from quadfmu.control they are the same, bit for bit, and every one
    of them is a row: a default changed in one place only fails here."""
    rows = {v["name"]: v for v in tomllib.loads(
        quadfmu_build.CONTROLLER_TOML.read_text(encoding="utf-8"))["variable"]}
    defaults = fmu_parameter_defaults()
    assert defaults, "no defaults to compare"
    for name, value in defaults.items():
        assert name in rows, name
        assert float(rows[name]["start"]) == value, name


# A new output, as a user adds one: its row at the end of model.toml (rows are only appended).
NEW_OUTPUT_ROW = '''
[[variable]]
name = "test_extra_output"
vr = 990
causality = "output"
variability = "continuous"
initial = "calculated"
unit = "m"
depends = []
run_depends = []
description = "An output added by tests/packaging/test_fmu_build.py to a scratch copy of the tree"
'''


def test_an_output_is_one_row_of_the_table(tmp_path):
    """In a scratch copy of the build's inputs, one output row added to model.toml and
    nothing else: the FMU declares it, the core's QuadOutputs has it (a field the binding
    copies into its variable), and the batch library's output rows are one wider, in the
    order the table's derived output list gives quadfmu.batch. Any of the four places an
    output used to be hand-kept in, left hand-kept, fails here."""
    import zipfile
    from ctypes import CDLL, byref, c_int

    from fmpy import read_model_description

    for name in ("fmu_src", "quadfmu_build", "quadfmu/parameter_sets"):
        shutil.copytree(ROOT / name, tmp_path / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("build_fmu.py", "docs/conventions.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ROOT / name, tmp_path / name)
    table = tmp_path / "fmu_src" / "Quadcopter" / "model.toml"
    table.write_text(table.read_text(encoding="utf-8") + NEW_OUTPUT_ROW, encoding="utf-8")
    fmu = tmp_path / "Quadcopter.fmu"
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    subprocess.run([sys.executable, str(tmp_path / "build_fmu.py"), "--output", str(fmu)],
                   cwd=tmp_path, env=env, check=True, capture_output=True, text=True)
    outputs = [u.variable.name for u in read_model_description(str(fmu)).outputs]
    assert outputs[-1] == "test_extra_output"
    with zipfile.ZipFile(fmu) as archive:
        header = archive.read("sources/quad_outputs.h").decode()
    assert "double test_extra_output;" in header and "OUTPUT(test_extra_output)" in header
    derived = subprocess.run(
        [sys.executable, "-c", "import quadfmu_build; print(*quadfmu_build.output_names("
         "quadfmu_build.load_spec()))"], cwd=tmp_path, env=env, check=True, capture_output=True,
        text=True).stdout.split()
    assert derived == outputs
    sizes = [c_int() for _ in range(4)]
    CDLL(str(tmp_path / "dist" / quadfmu_build.batch_library_name())).quad_batch_layout(
        *map(byref, sizes))
    assert sizes[2].value == len(outputs)


def _initial_outputs(unzipped: str, md, names: list[str], change: tuple | None) -> list | None:
    """The outputs `names` right after initialisation, with one start value changed
    (name, value) first; None if the FMU refuses that value."""
    from fmpy.fmi2 import FMU2Slave

    var = {v.name: v for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="deps")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        if change is not None:
            v = var[change[0]]
            (fmu.setReal if v.type == "Real" else fmu.setInteger)([v.valueReference],
                                                                  [change[1]])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu.getReal([var[n].valueReference for n in names])
    except Exception:  # the FMU refused the changed value: nothing to learn from it
        return None
    finally:
        fmu.freeInstance()


# Each model's FMU fixture (tests/conftest.py) and its table.
MODELS = {"Quadcopter": ("fmu_path", quadfmu_build.MODEL_TOML),
          "QuadController": ("controller_fmu_path", quadfmu_build.CONTROLLER_TOML),
          "QuadClosedLoop": ("closed_loop_fmu_path", quadfmu_build.CLOSED_LOOP_TOML),
          "QuadSensors": ("sensors_fmu_path", quadfmu_build.SENSORS_TOML),
          "QuadEstimator": ("estimator_fmu_path", quadfmu_build.ESTIMATOR_TOML)}


@pytest.mark.parametrize("model", list(MODELS))
def test_no_output_depends_on_a_start_value_its_depends_list_leaves_out(model, request,
                                                                         tmp_path):
    """The InitialUnknowns' dependencies the built FMU declares (from its table's depends
    lists) checked in full, not spot-checked: every parameter, input and exact start value
    is changed in turn, and an output whose value after initialisation changes with it must
    list it. A dependency dropped from any row fails here (a listed one that shows no effect
    is allowed: a change need not move every output it may)."""
    from fmpy import extract, read_model_description

    fixture, table = MODELS[model]
    fmu_path = request.getfixturevalue(fixture)
    unzipped = extract(str(fmu_path), unzipdir=str(tmp_path / "unzipped"))
    md = read_model_description(str(fmu_path))
    rows = {v["name"]: v for v in quadfmu_build.load_spec(table)["variable"]}
    outputs = [n for n, v in rows.items()
               if v["causality"] == "output" and v.get("initial") == "calculated"]
    base = _initial_outputs(unzipped, md, outputs, None)
    knobs = [v for v in md.modelVariables if v.causality in ("parameter", "input")
             or (v.causality == "output" and v.initial == "exact")]
    assert len(knobs) > 10 and outputs
    # What the model description declares, which is what a tool reads: an InitialUnknown
    # depends on knowns only (FMI 2.0, 2.2.8), not on another unknown (the closed loop's n1..n4).
    declared = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    known = {v.name for v in knobs}
    for name in outputs:
        assert declared[name] <= known, f"{name} depends on unknowns {declared[name] - known}"
    for v in knobs:
        start = float(v.start) if v.type == "Real" else int(v.start)
        if v.type == "Real":
            value = start * 1.25 + 0.1  # a change well above rounding, inside most ranges
            if v.max is not None and value > float(v.max):
                value = start - 0.1 * (abs(start) + 1.0)
        else:
            value = start + 1 if v.max is None or start + 1 <= int(v.max) else start - 1
        got = _initial_outputs(unzipped, md, outputs, (v.name, value))
        if got is None:
            continue
        for name, before, after in zip(outputs, base, got, strict=True):
            if after != before:
                assert v.name in declared[name], \
                    f"{name} changes with {v.name} but its dependencies leave it out"
