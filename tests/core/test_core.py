"""The C model core alone, compiled without any FMI header (tests/c/test_core.c)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from harness import CORE_FLAGS, build_core_test

from quadfmu import fmu as fmu_module

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def core_test_binary(tmp_path_factory):
    return build_core_test(tmp_path_factory.mktemp("core") / "test_core")


def test_core_compiles_without_fmi_headers():
    core = ("quad_model.c", "quad_model.h", "quad_physics.h")
    source = "".join((ROOT / "fmu_src" / "core" / f).read_text() for f in core)
    assert "fmi2" not in source
    assert "malloc" not in source and "printf" not in source


def test_core_checks_pass(core_test_binary):
    out = subprocess.run([str(core_test_binary)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    # The last line is "N failed": exactly 0 (endswith("0 failed") also takes "10 failed").
    assert out.stdout.strip().splitlines()[-1] == "0 failed"
    assert out.stdout.count("ok ") >= 10


def test_the_cores_defaults_beyond_the_paper_are_the_tables_start_values(tmp_path):
    """quad_params_defaults sets the extensions' defaults from quad_parameters.h, generated
    from model.toml's start values, which the FMU and the batch path start from too. Every
    field it sets must equal its row's start, so that the C core's tests test the defaults
    users get."""
    build = fmu_module._build_module()
    spec = build.load_spec()
    build.write_core_headers(tmp_path, spec)
    (tmp_path / "defaults.c").write_text(
        '#include <stdio.h>\n#include <string.h>\n#include "quad_model.h"\n'
        '#include "quad_parameters.h"\n'
        "int main(void) {\n    QuadParams p;\n    memset(&p, 0, sizeof p);\n"
        "    quad_params_defaults(&p);\n"
        '#define SHOW_REAL(name) printf(#name " %.17g\\n", p.name);\n'
        '#define SHOW_INTEGER(name) printf(#name " %d\\n", (int)p.name);\n'
        "    QUAD_PARAMS_FIELDS(SHOW_REAL, SHOW_INTEGER)\n    return 0;\n}\n")
    cc = shutil.which("cc") or shutil.which("gcc")
    exe = tmp_path / "defaults"
    subprocess.run([cc, *CORE_FLAGS, "-I", str(tmp_path), "-I", str(ROOT / "fmu_src" / "core"),
                    str(tmp_path / "defaults.c"), str(ROOT / "fmu_src" / "core" / "quad_model.c"),
                    "-o", str(exe), "-lm"], check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    core = {name: float(value) for name, value in (line.split() for line in out.splitlines())}
    rows = {row["name"]: row for row in build.core_parameters(spec)}
    # The paper's nine come from a parameter set; quad_params_defaults leaves them alone.
    paper = {"m", "g", "l", "Ixx", "Iyy", "Izz", "b", "d", "Jtp"}
    beyond = {name: float(row["start"]) for name, row in rows.items() if name not in paper}
    assert len(beyond) >= 15
    assert {name: core[name] for name in beyond} == beyond
    assert all(core[name] == 0.0 for name in paper)
