"""The built FMU as a tool sees it: validation, the variable table, the build itself."""

from __future__ import annotations

import hashlib
import math
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from quadfmu import fmu as fmu_module

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def table():
    return fmu_module.variable_table()


@pytest.fixture(scope="module")
def xml_root(fmu_path):
    with zipfile.ZipFile(fmu_path) as zf:
        return ElementTree.fromstring(zf.read("modelDescription.xml"))


def test_fmpy_validate_reports_no_problem(fmu_path):
    assert validate_fmu(str(fmu_path)) == []


def test_fmpy_validate_command_line_is_clean(fmu_path):
    fmpy_cli = shutil.which("fmpy")
    assert fmpy_cli, "fmpy's console script is not on PATH"
    out = subprocess.run([fmpy_cli, "validate", str(fmu_path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "No problems found" in out.stdout


def test_fmu_holds_description_binary_sources_and_documentation(fmu_path):
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
    assert {
        "modelDescription.xml",
        "binaries/linux64/Quadcopter.so",
        "sources/quad_model.c",
        "sources/quad_model.h",
        "sources/quad_physics.h",
        "sources/quad_fmu.c",
        "sources/fmu_glue.c",
        "sources/fmu_glue.h",
        "sources/fmu_model.h",
        "sources/fmi2_glue.c",
        "sources/quadcopter_variables.h",
        "sources/quad_parameters.h",
        "documentation/index.html",
    } <= names


def test_variables_match_the_table(fmu_path, table, xml_root):
    md = read_model_description(str(fmu_path))
    initial = {v.get("name"): v.get("initial") for v in xml_root.iter("ScalarVariable")}
    built = {v.name: v for v in md.modelVariables}
    assert list(built) == [v["name"] for v in table["variable"]]
    for spec in table["variable"]:
        var = built[spec["name"]]
        assert var.valueReference == spec["vr"], spec["name"]
        assert var.type == spec.get("type", "Real"), spec["name"]
        assert var.causality == spec["causality"], spec["name"]
        assert var.variability == spec["variability"], spec["name"]
        assert initial[spec["name"]] == spec.get("initial"), spec["name"]
        assert var.description == spec["description"], spec["name"]
        assert re.search(r"\b(eqs?\.|Table 1)", var.description), spec["name"]
        assert (var.unit or None) == spec.get("unit"), spec["name"]
        if "start" in spec:
            assert float(var.start) == spec["start"], spec["name"]
        for key in ("min", "max"):
            if key in spec:
                assert float(getattr(var, key)) == spec[key], (spec["name"], key)


def test_parameter_defaults_are_the_paper_set(fmu_path):
    import tomllib

    paper = tomllib.loads(fmu_module.PAPER_SET.read_text())["parameters"]
    md = read_model_description(str(fmu_path))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    for name, entry in paper.items():
        assert starts[name] == entry["value"], name


def test_interface_names_other_parts_rely_on(fmu_path):
    md = read_model_description(str(fmu_path))
    by_name = {v.name: v for v in md.modelVariables}
    for n in ("n1", "n2", "n3", "n4"):
        assert by_name[n].causality == "input" and float(by_name[n].start) == 3760.0
        assert by_name[n].unit == "rpm"
    for name in ("X", "Y", "Z", "phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "p", "q", "r"):
        assert by_name[name].causality == "output" and by_name[name].initial == "exact"
    for name in ("u", "v", "w", "qw", "qx", "qy", "qz", "U1", "U2", "U3", "U4"):
        assert by_name[name].causality == "output" and by_name[name].initial == "calculated"
    for name in ("phi", "theta", "psi"):
        assert by_name[name].unit == "rad" and by_name[name].displayUnit == "deg"
    for name in ("m", "g", "l", "Ixx", "Iyy", "Izz", "b", "d", "Jtp", "internal_step"):
        assert by_name[name].causality == "parameter"
    assert by_name["formulation"].type == "Integer"


def test_rpm_unit_is_defined_with_base_unit_rad_per_s(xml_root):
    units = {u.get("name"): u for u in xml_root.iter("Unit")}
    base = units["rpm"].find("BaseUnit")
    assert base.get("rad") == "1" and base.get("s") == "-1"
    assert math.isclose(float(base.get("factor")), math.pi / 30, rel_tol=1e-15)
    deg = units["rad"].find("DisplayUnit")
    assert deg.get("name") == "deg"
    assert math.isclose(float(deg.get("factor")), 180 / math.pi, rel_tol=1e-15)
    used = {v.get("unit") for v in xml_root.iter("Real") if v.get("unit")}
    assert used <= set(units), used - set(units)


def test_capabilities_and_source_files(xml_root):
    cs = xml_root.find("CoSimulation")
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert cs.get("canSerializeFMUstate") == "true"
    assert cs.get("canBeInstantiatedOnlyOncePerProcess") == "false"
    files = [f.get("name") for f in cs.find("SourceFiles")]
    assert files == ["quad_model.c", "quad_fmu.c", "fmu_glue.c", "fmi2_glue.c"]
    exp = xml_root.find("DefaultExperiment")
    assert float(exp.get("stopTime")) == 5.0 and float(exp.get("stepSize")) > 0


def test_model_structure_lists_outputs_and_initial_unknowns(xml_root, table):
    variables = [v["name"] for v in table["variable"]]
    index = {name: i + 1 for i, name in enumerate(variables)}
    outputs = {int(u.get("index")): u.get("dependencies")
               for u in xml_root.find("ModelStructure/Outputs")}
    expected_outputs = {index[v["name"]] for v in table["variable"] if v["causality"] == "output"}
    assert set(outputs) == expected_outputs
    # The pose depends on its state only; U1 is a direct feedthrough of all four rpm and
    # of no other input, and follows the rotor states of the lag.
    assert outputs[index["X"]] == str(index["state.X"])
    inputs = {index[v["name"]] for v in table["variable"] if v["causality"] == "input"}
    u1 = set(map(int, outputs[index["U1"]].split()))
    assert u1 & inputs == {index[n] for n in ("n1", "n2", "n3", "n4")}
    assert u1 - inputs == {index[f"state.n{i}"] for i in range(1, 5)}
    derivatives = {int(u.get("index")): u.get("dependencies")
                   for u in xml_root.find("ModelStructure/Derivatives")}
    assert set(derivatives) == {index[v["name"]] for v in table["variable"]
                                if "derivative_of" in v}
    # dp/dt: the gyroscopic and Euler terms in q and r, the rotor torques in every rpm;
    # beyond the paper, the rotational drag in p, the rotor states of the lag and the
    # external torques.
    assert sorted(map(int, derivatives[index["der(state.p)"]].split())) == sorted(
        index[n] for n in ("state.q", "state.r", "n1", "n2", "n3", "n4", "state.p",
                           "state.n1", "state.n2", "state.n3", "state.n4",
                           "Mx_B", "My_B", "Mz_B"))
    initial = {int(u.get("index")) for u in xml_root.find("ModelStructure/InitialUnknowns")}
    assert initial == {index[v["name"]] for v in table["variable"]
                       if v.get("initial") == "calculated"
                       and v["causality"] in ("output", "local")}


def test_binary_exports_every_fmi2_cosimulation_function(fmu_path, tmp_path):
    with zipfile.ZipFile(fmu_path) as zf:
        zf.extract("binaries/linux64/Quadcopter.so", tmp_path)
    so = tmp_path / "binaries/linux64/Quadcopter.so"
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                         text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if " T " in line}
    build = fmu_module._build_module()
    assert set(build.FMI2_CS_FUNCTIONS) | set(build.FMI2_ME_FUNCTIONS) <= exported
    # -fvisibility=hidden: the core's own symbols stay private.
    assert not any(name.startswith("quad_") for name in exported)


def test_same_sources_give_a_byte_identical_fmu(tmp_path, no_build_cache):
    a = fmu_module.build(tmp_path / "a.fmu")
    b = fmu_module.build(tmp_path / "b.fmu")
    assert hashlib.sha256(a.read_bytes()).digest() == hashlib.sha256(b.read_bytes()).digest()


def test_build_without_compiler_names_the_problem(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "build_fmu.py"), "--cc", "no-such-cc",
         "--output", str(tmp_path / "x.fmu")],
        capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 2
    assert "no C compiler found" in out.stderr and "no-such-cc" in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "x.fmu").exists()


def test_build_without_fmpy_names_the_problem(tmp_path):
    # Hide fmpy from the build script by running it with a stub that makes the import
    # machinery find nothing.
    code = (
        "import importlib.util, sys, runpy\n"
        "real = importlib.util.find_spec\n"
        "importlib.util.find_spec = lambda n, *a: None if n == 'fmpy' else real(n, *a)\n"
        f"sys.argv = ['build_fmu.py', '--output', {str(tmp_path / 'x.fmu')!r}]\n"
        f"runpy.run_path({str(ROOT / 'build_fmu.py')!r}, run_name='__main__')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2
    assert "fmpy is not installed" in out.stderr
    assert "Traceback" not in out.stderr


def test_failed_build_leaves_no_half_file(tmp_path, monkeypatch):
    build = fmu_module._build_module()
    target = tmp_path / "x.fmu"
    with pytest.raises(build.BuildError):
        build.build(target, extra_cflags=["-DQUAD_FORCE_ERROR", "-include", "/nonexistent.h"])
    assert list(tmp_path.iterdir()) == []
