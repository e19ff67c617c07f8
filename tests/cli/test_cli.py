"""The `quadfmu` command as a user runs it (subprocesses): every command's --help, the
outputs against the FMU driven directly and against `fmpy simulate`, one-line errors with
no traceback, and the hook to the viewer package."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.util import read_csv as fmpy_read_csv

from quadfmu.model.paper import CASES

REPO = Path(__file__).resolve().parents[2]


def quadfmu(*args, cwd, env=None, timeout=120):
    """Runs `python -m quadfmu ARGS` in `cwd` (not the repository, so that only the
    installed packages, or a PYTHONPATH a test sets, are importable)."""
    return subprocess.run([sys.executable, "-m", "quadfmu", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env)


def outputs_in(path) -> dict[str, np.ndarray]:
    data = fmpy_read_csv(path)
    return {name: data[name] for name in data.dtype.names}


def drive_fmu_directly(fmu_path, rpm, stop_time=5.0, step=0.01) -> dict[str, float]:
    """The FMU through fmpy's FMU2Slave and nothing of quadfmu: start values, init, doStep
    of h from t_k = k*h, then every output at the end."""
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="direct")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        fmu.setReal([vr[f"n{i + 1}"] for i in range(4)], list(rpm))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        steps = round(stop_time / step)
        for k in range(steps):
            fmu.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
        values = fmu.getReal([vr[n] for n in outputs])
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return dict(zip(outputs, values, strict=True))


# ---- help and the happy paths -------------------------------------------------------------


@pytest.mark.parametrize("command", ["", "build", "simulate", "paper", "info"])
def test_every_command_has_help_with_examples(tmp_path, command):
    run = quadfmu(*([command] if command else []), "--help", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "examples:" in run.stdout and "quadfmu" in run.stdout


def test_console_script_is_installed_and_runs(tmp_path):
    script = shutil.which("quadfmu")
    assert script, "the quadfmu console script is not on PATH (pip install -e .)"
    run = subprocess.run([script, "--help"], capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0 and "simulate" in run.stdout


def test_simulate_case_3_csv_last_row_matches_the_fmu_driven_directly(tmp_path, fmu_path):
    run = quadfmu("simulate", "--case", "3", "--stop-time", "5", "--output", "run.csv",
                  cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    table = outputs_in(tmp_path / "run.csv")
    assert table["time"][-1] == 5.0 and len(table["time"]) == 501
    direct = drive_fmu_directly(fmu_path, CASES[3])
    for name, value in direct.items():
        # The same FMU, the same start values and the same doStep sizes: bit for bit.
        assert table[name][-1] == value, name
    assert (tmp_path / "run.csv.json").is_file()
    assert "theta" in run.stdout and "deg" in run.stdout  # the summary


def test_fmpy_simulate_start_values_equals_quadfmu_simulate_case_2(tmp_path, fmu_path):
    fmpy = subprocess.run(
        [sys.executable, "-m", "fmpy", "simulate", str(fmu_path),
         "--start-values", "n2", "3759", "n4", "3761", "--output-file", "fmpy.csv"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert fmpy.returncode == 0, fmpy.stderr
    ours = quadfmu("simulate", "--case", "2", "--output", "ours.csv", cwd=tmp_path)
    assert ours.returncode == 0, ours.stderr
    theirs, mine = outputs_in(tmp_path / "fmpy.csv"), outputs_in(tmp_path / "ours.csv")
    # fmpy's defaults come from the FMU's DefaultExperiment: 0..5 s at 0.01 s.
    assert len(theirs["time"]) == 501
    for name in theirs:  # fmpy records the outputs; quadfmu the inputs too
        # One FMU and the same calls but for the step sizes: fmpy passes t_k+1 - t_k, which
        # differs from h = 0.01 in the last bits, quadfmu passes h. Over 500 steps that is
        # rounding (observed 7e-15 relative), far inside 1e-11.
        np.testing.assert_allclose(mine[name], theirs[name], rtol=1e-11, atol=1e-13,
                                   err_msg=name)


def test_fmpy_simulate_input_file_equals_quadfmu_input_file(tmp_path, fmu_path):
    (tmp_path / "rpm.csv").write_text(
        '"time","n1","n2","n3","n4"\n'
        "0,3760,3760,3760,3760\n"
        "1,3760,3759,3760,3761\n"
        "1,3759,3760,3761,3760\n"
        "2,3759,3761,3759,3761\n")
    fmpy = subprocess.run(
        [sys.executable, "-m", "fmpy", "simulate", str(fmu_path), "--stop-time", "2",
         "--input-file", "rpm.csv", "--output-file", "fmpy.csv"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert fmpy.returncode == 0, fmpy.stderr
    ours = quadfmu("simulate", "--input-file", "rpm.csv", "--stop-time", "2",
                   "--output", "ours.csv", cwd=tmp_path)
    assert ours.returncode == 0, ours.stderr
    theirs, mine = outputs_in(tmp_path / "fmpy.csv"), outputs_in(tmp_path / "ours.csv")
    for name in theirs:
        # The table goes to fmpy's own input handling unchanged: identical numbers.
        np.testing.assert_array_equal(mine[name], theirs[name], err_msg=name)


def test_simulate_writes_csv_to_stdout_and_plots(tmp_path):
    run = quadfmu("simulate", "--rpm", "3760", "3759", "3760", "3761", "--stop-time", "1",
                  "--outputs", "Z,phi", "--output", "-", "--plot", "plots", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0] == '"time","n1","n2","n3","n4","Z","phi"' and len(lines) == 102
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert pngs == ["attitude.png", "position.png", "rotor_speeds.png"]  # no U outputs
    assert all((tmp_path / "plots" / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_simulate_takes_param_set_params_formulation_and_initial(tmp_path):
    run = quadfmu("simulate", "--rpm", "1946", "1946", "1946", "1946", "--param-set", "os4",
                  "--param", "Jtp=1e-5", "--formulation", "hybrid", "--initial", "Z=2",
                  "--stop-time", "1", "--output", "run.csv", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    import quadfmu as api

    result = api.read_csv(tmp_path / "run.csv")
    assert result.parameter_set == "os4" and result.parameters["Jtp"] == 1e-5
    assert result.settings["formulation"] == "hybrid" and result["Z"][0] == 2.0


def test_info_shows_variables_units_parameters_and_capabilities(tmp_path, fmu_path):
    run = quadfmu("info", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    md = read_model_description(str(fmu_path))
    assert md.guid in run.stdout
    assert "canGetAndSetFMUstate=yes" in run.stdout
    assert "canSerializeFMUstate=yes" in run.stdout
    for line in ("n1", "rpm", "phi", "internal_step", "formulation", "crazyflie2"):
        assert line in run.stdout


def test_build_writes_an_fmu_where_asked(tmp_path):
    run = quadfmu("build", "--output", tmp_path / "Q.fmu", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    guid = read_model_description(str(tmp_path / "Q.fmu")).guid
    assert guid in run.stdout


# ---- bad input: one line, a non-zero exit, no traceback ---------------------------------

BAD_INPUT = [
    (["simulate"], "one of the arguments --case --rpm --input-file --throttle is required"),
    (["simulate", "--case", "9"], "invalid choice: 9"),
    (["simulate", "--rpm", "3760", "3760", "3760", "-1"], "n4 = -1 rpm is out of range"),
    (["simulate", "--rpm", "3760", "3760", "nan", "3760"], "n3 = nan is not a finite"),
    (["simulate", "--rpm", "3760", "3760"], "expected 4 arguments"),
    (["simulate", "--case", "2", "--param", "mass=1"], "unknown parameter 'mass'"),
    (["simulate", "--case", "2", "--param", "Iyyy=1"], "did you mean 'Iyy'"),
    (["simulate", "--case", "2", "--param", "m"], "expected NAME=VALUE"),
    (["simulate", "--case", "2", "--param", "m=heavy"], "not a number"),
    (["simulate", "--case", "2", "--param", "m=0"], "m = 0 kg must be > 0"),
    (["simulate", "--case", "2", "--stop-time", "0"], "must be a positive number"),
    (["simulate", "--case", "2", "--step", "-0.01"], "must be a positive number"),
    (["simulate", "--case", "2", "--step", "9"], "longer than stop_time"),
    (["simulate", "--case", "2", "--outputs", "phii"], "did you mean 'phi'"),
    (["simulate", "--case", "2", "--initial", "z=1"], "did you mean 'Z'"),
    (["simulate", "--case", "2", "--param-set", "os5"], "did you mean 'os4'"),
    (["simulate", "--case", "2", "--formulation", "euler"], "invalid choice: 'euler'"),
    (["simulate", "--case", "2", "--hold"], "--hold applies to --input-file only"),
    (["simulate", "--input-file", "missing.csv"], "missing.csv: no such file"),
    (["simulate", "--input-file", "bad.csv"], "bad.csv, line 3, column 3 (n2): 'x' is not"),
    (["simulate", "--case", "2", "--fmu", "nowhere.fmu"], "FMU not found: nowhere.fmu"),
    (["paper"], "the following arguments are required: --out"),
    (["paper", "--out", "afile"], "exists and is not a directory"),
    (["paper", "--out", "p", "--param-set", "nope"], "unknown parameter set 'nope'"),
    (["info", "--fmu", "nowhere.fmu"], "FMU not found"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    ([], "no command given"),
]


@pytest.mark.parametrize(("args", "message"), BAD_INPUT, ids=[m for _, m in BAD_INPUT])
def test_bad_input_gives_one_line_error_and_exit_2(tmp_path, args, message):
    (tmp_path / "bad.csv").write_text('"time","n1","n2","n3","n4"\n0,1,2,3,4\n1,1,x,3,4\n')
    (tmp_path / "afile").write_text("")
    run = quadfmu(*args, cwd=tmp_path)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("quadfmu: error: ") and message in lines[0]
    assert "Traceback" not in run.stderr + run.stdout


def test_fmu_refusal_gives_one_line_with_the_fmus_message_and_exit_1(tmp_path):
    run = quadfmu("simulate", "--case", "1", "--param", "internal_step=1e-12", cwd=tmp_path)
    assert run.returncode == 1
    assert run.stderr.strip() == (
        "quadfmu: error: the FMU refused fmi2DoStep: communicationStepSize = 0.01 s would "
        "need 10000000000 RK4 sub-steps of internal_step = 1e-12 s (at most 100000000 per "
        "call: docs/fmu-robustness.md, \"What a step costs\")")


# ---- the viewer hook --------------------------------------------------------------------


def _fake_viewer(root: Path, cli: str, rerun_export: str) -> dict:
    package = root / "fake_viewer"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "cli.py").write_text(textwrap.dedent(cli))
    (package / "rerun_export.py").write_text(textwrap.dedent(rerun_export))
    # The fake stands in for quadfmu.viewer: a sitecustomize on the PYTHONPATH puts it in
    # sys.modules at start-up, where an import looks before any finder (quadfmu's own
    # finds the checkout's viewer/ folder).
    (root / "sitecustomize.py").write_text(textwrap.dedent(f"""
        import importlib.util, sys
        spec = importlib.util.spec_from_file_location(
            "quadfmu.viewer", {str(package / "__init__.py")!r},
            submodule_search_locations=[{str(package)!r}])
        sys.modules[spec.name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[spec.name])
        """))
    # The fake first; then the PYTHONPATH the session has (the worktree's quadfmu).
    path = os.pathsep.join([str(root), *filter(None, [os.environ.get("PYTHONPATH")])])
    return {**os.environ, "PYTHONPATH": path}


def test_view_and_rrd_call_the_viewer_through_its_three_names(tmp_path):
    env = _fake_viewer(tmp_path / "fake", """
        def add_view_arguments(parser):
            parser.add_argument("--case", type=int)
        def run_view(args, result_loader):
            result = result_loader(args.case)
            print("viewing", len(result), result.settings["input"])
            return 0
        """, """
        def write_rrd(result, path):
            path.write_text(f"{len(result)} {result.final()['phi']!r}")
        """)
    helped = quadfmu("view", "--help", cwd=tmp_path, env=env)
    assert helped.returncode == 0 and "--case" in helped.stdout  # the viewer's own option
    assert "examples:" in helped.stdout
    view = quadfmu("view", "--case", "2", cwd=tmp_path, env=env)
    assert view.returncode == 0, view.stderr
    assert view.stdout.strip() == "viewing 501 constant 3760 3759 3760 3761 rpm"
    rrd = quadfmu("simulate", "--case", "2", "--rrd", "run.rrd", cwd=tmp_path, env=env)
    assert rrd.returncode == 0, rrd.stderr
    count, phi = (tmp_path / "run.rrd").read_text().split()
    # Case 2 rolls to 0.5274 rad (30.2 deg) at 5 s; 1e-3 rad only checks it is that run.
    assert count == "501" and abs(float(phi) - 0.5274) < 1e-3


def test_missing_viewer_gives_a_clear_error_naming_the_extra(tmp_path):
    env = _fake_viewer(tmp_path / "fake", "raise ImportError('No module named viser')",
                       "raise ImportError('No module named rerun')")
    for args in (["view", "--help"], ["simulate", "--case", "2", "--rrd", "run.rrd"]):
        run = quadfmu(*args, cwd=tmp_path, env=env)
        assert run.returncode == 1, run.stderr
        lines = run.stderr.strip().splitlines()
        assert len(lines) == 1 and "needs the viewer extra" in lines[0]
        # From another folder than the checkout: the checkout's path, not '.'.
        assert f"pip install -e '{REPO}[viewer]'" in lines[0] and "Traceback" not in run.stderr


# ---- what a user meets first: files, damaged FMUs, pipes, versions ------------------------


def test_build_writes_files_readable_as_the_umask_allows(tmp_path):
    # umask 027 gives 0640 and 0750: neither mkstemp's 0600 nor a hard-coded 0644/0755.
    # The library under its usual name, so that the run's build cache has it (the name is
    # in the link command, which the cache's key holds).
    build = (f"import sys; sys.path.insert(0, {str(REPO)!r}); import quadfmu_build; "
             f"quadfmu_build.build({str(tmp_path / 'Q.fmu')!r}); "
             f"quadfmu_build.build_batch_library({str(tmp_path / 'libquadbatch.so')!r})")
    run = subprocess.run([sys.executable, "-c", build], capture_output=True, text=True,
                         timeout=300, umask=0o027)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "Q.fmu").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "libquadbatch.so").stat().st_mode & 0o777 == 0o750
    # No leftovers.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Q.fmu", "libquadbatch.so"]


def _damaged_fmus(good: Path, folder: Path) -> dict[str, Path]:
    import zipfile

    data = good.read_bytes()
    paths = {name: folder / f"{name}.fmu" for name in
             ("truncated", "not_a_zip", "no_model_description", "broken_xml")}
    paths["truncated"].write_bytes(data[: len(data) // 2])
    paths["not_a_zip"].write_text("this is not an FMU\n")
    with zipfile.ZipFile(good) as src:
        members = {n: src.read(n) for n in src.namelist()}
    with zipfile.ZipFile(paths["no_model_description"], "w") as z:
        for name, content in members.items():
            if name != "modelDescription.xml":
                z.writestr(name, content)
    with zipfile.ZipFile(paths["broken_xml"], "w") as z:
        for name, content in members.items():
            z.writestr(name, content[:200] if name == "modelDescription.xml" else content)
    return paths


DAMAGE = {  # damage -> (command, words of the one-line message)
    "truncated": (["info"], "not a readable zip archive"),
    "not_a_zip": (["simulate", "--case", "1"], "not a readable zip archive"),
    "no_model_description": (["info"], "has no modelDescription.xml"),
    "broken_xml": (["simulate", "--case", "1"], "modelDescription.xml is not well-formed XML"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_fmu_gives_one_line_naming_the_file_and_exit_2(tmp_path, fmu_path, damage):
    path = _damaged_fmus(fmu_path, tmp_path)[damage]
    command, words = DAMAGE[damage]
    run = quadfmu(*command, "--fmu", path, cwd=tmp_path)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"quadfmu: error: {path}: "), run.stderr
    assert words in lines[0] and "internal error" not in lines[0]


def test_damaged_default_fmu_is_rebuilt(tmp_path, monkeypatch, capsys):
    from quadfmu import cli
    from quadfmu import fmu as fmu_module

    default = tmp_path / "dist" / "Quadcopter.fmu"
    default.parent.mkdir()
    default.write_bytes(b"PK\x03\x04 half an FMU")  # newer than its sources: not stale
    monkeypatch.setattr(fmu_module, "DIST", default.parent)  # the checkout's dist/
    monkeypatch.delenv("QUADFMU_FMU", raising=False)
    assert cli.main(["info"]) == 0
    out, err = capsys.readouterr()
    assert f"building {default} (not an FMU" in err and str(default) in out
    assert fmu_module.fmu_damage(default) is None
    assert read_model_description(str(default)).modelName == "Quadcopter"


@pytest.mark.parametrize("args", [
    ["simulate", "--case", "1", "--stop-time", "0.1", "--output", "no/such/dir/run.csv"],
    ["simulate", "--case", "1", "--stop-time", "0.1", "--rrd", "no/such/dir/run.rrd"],
    ["build", "--output", "no/such/dir/Q.fmu"],
], ids=["simulate-output", "simulate-rrd", "build-output"])
def test_output_into_a_missing_directory_is_refused_and_makes_no_folder(tmp_path, args):
    run = quadfmu(*args, cwd=tmp_path)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "the directory no/such/dir does not exist" in lines[0]
    assert not (tmp_path / "no").exists()


def test_version_prints_the_installed_version(tmp_path):
    from importlib.metadata import version

    run = quadfmu("--version", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == f"quadfmu {version('quadfmu')}"


def test_closed_pipe_ends_quietly(tmp_path, fmu_path):
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first write: `quadfmu info | head -0`
    try:
        run = subprocess.run([sys.executable, "-m", "quadfmu", "info"], cwd=tmp_path,
                             stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert run.stderr == ""
    assert run.returncode == 141  # 128 + SIGPIPE, what a shell shows for `yes | head -1`


def test_info_columns_line_up_and_both_interfaces_are_named(tmp_path, fmu_path):
    run = quadfmu("info", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    md = read_model_description(str(fmu_path))
    units = {v.name: v.unit for v in md.modelVariables if v.unit}
    rows = [line for line in run.stdout.splitlines()
            if line.startswith("  ") and line.split()[0] in units]
    assert any(line.split()[0] == "ground_effect_radius" for line in rows)
    columns = {line.index(" " + units[line.split()[0]] + " ") for line in rows}
    assert len(columns) == 1, "the unit column is not aligned"
    fmi = next(line for line in run.stdout.splitlines() if line.split()[:1] == ["FMI"])
    assert "Model Exchange" in fmi and "co-simulation" in fmi


@pytest.mark.parametrize("command", ["build", "simulate", "paper", "info", "sweep", "view"])
def test_help_examples_show_the_command_they_document(tmp_path, command):
    run = quadfmu(command, "--help", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    examples = run.stdout.split("examples:", 1)[1].split("\n\n", 1)[0]
    shown = [line.split() for line in examples.splitlines() if line.strip().startswith("quadfmu")]
    assert shown, examples
    for words in shown:
        assert words[1] == command, words
        assert "--help" not in words, words  # an example of something, not of help


def test_rrd_tells_how_to_open_the_recording(tmp_path):
    env = _fake_viewer(tmp_path / "fake", "def add_view_arguments(parser): pass\n", """
        def write_rrd(result, path):
            path.write_text("a recording")
        """)
    run = quadfmu("simulate", "--case", "1", "--stop-time", "0.1", "--rrd", "r.rrd",
                  cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    assert "rerun r.rrd" in run.stderr
