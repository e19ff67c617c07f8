"""What a new user meets first, second round (issue 24): a typo in --set, a damaged file, an
abbreviated option, fmpy's warnings, a missing extra, a file that cannot be written, an
interrupted paper run, a slow --help, a NaN in a CSV to view. Each answer is one clear line
with the exit status docs/cli.md gives: 2 for bad input, 1 for a run that fails."""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from test_cli import quadfmu

REPO = Path(__file__).resolve().parents[2]


def one_error_line(run, status: int) -> str:
    """The single `quadfmu: error: ...` line of a run that ended with `status`."""
    assert run.returncode == status, (run.returncode, run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert "Traceback" not in run.stderr and "internal error" not in lines[0], run.stderr
    return lines[0]


# ---- 1. --set on a component the system does not have ------------------------------------


def test_system_set_on_an_unknown_component_is_refused_with_the_names_there_are(
        tmp_path, hover_ssp_path):
    line = one_error_line(quadfmu("system", hover_ssp_path, "--set", "ctrl.X_ref=1",
                                  "--stop-time", "0.1", cwd=tmp_path), 2)
    assert "unknown component 'ctrl'" in line
    assert line.endswith("valid names: quadcopter, controller"), line


def test_libcosim_start_values_on_an_unknown_component_are_refused(hover_ssp_path):
    pytest.importorskip("libcosimpy")
    from quadfmu.errors import UnknownNameError
    from quadfmu.fmu import system

    with pytest.raises(UnknownNameError, match="unknown component 'ctrl'"):
        system.run_libcosim(hover_ssp_path, stop_time=0.01, start_values={"ctrl": {"X_ref": 1}})


# ---- 2. one answer for a damaged FMU or SSP, everywhere ----------------------------------


def _damaged(tmp_path: Path, hover_ssp: Path) -> dict[str, Path]:
    files = {"not_a_zip.fmu": b"this is not an FMU\n", "not_a_zip.ssp": b"nor an SSP\n"}
    paths = {}
    for name, data in files.items():
        paths[name] = tmp_path / name
        paths[name].write_bytes(data)
    paths["no_ssd.ssp"] = tmp_path / "no_ssd.ssp"
    with zipfile.ZipFile(paths["no_ssd.ssp"], "w") as z:
        z.writestr("resources/readme.txt", "no SystemStructure.ssd here")
    # The SSP itself whole, the quadcopter FMU inside it cut in half.
    paths["broken_component.ssp"] = tmp_path / "broken_component.ssp"
    with zipfile.ZipFile(hover_ssp) as src, \
            zipfile.ZipFile(paths["broken_component.ssp"], "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "resources/Quadcopter.fmu":
                data = data[: len(data) // 2]
            dst.writestr(info.filename, data)
    return paths


DAMAGED = [  # (command with {file}, file, words of the message)
    (["system", "{file}"], "not_a_zip.fmu", "not a readable zip archive"),
    (["system", "{file}"], "not_a_zip.ssp", "not a readable zip archive"),
    (["system", "{file}"], "no_ssd.ssp", "the archive has no SystemStructure.ssd"),
    (["system", "{file}"], "broken_component.ssp",
     "component 'quadcopter', resources/Quadcopter.fmu: not an FMU, or a truncated one"),
    (["simulate", "--case", "1", "--fmu", "{file}"], "not_a_zip.fmu", "not a readable zip"),
    (["info", "--fmu", "{file}"], "not_a_zip.ssp", "not a readable zip archive"),
    (["paper", "--out", "p", "--fmu", "{file}"], "not_a_zip.fmu", "not a readable zip"),
    (["endurance", "--fmu", "{file}"], "not_a_zip.fmu", "not a readable zip archive"),
]


@pytest.mark.parametrize(("command", "name", "words"), DAMAGED,
                         ids=[f"{c[0]}-{n}" for c, n, _ in DAMAGED])
def test_a_damaged_file_gives_one_line_naming_it_and_exit_2_in_every_command(
        tmp_path, hover_ssp_path, command, name, words):
    path = _damaged(tmp_path, hover_ssp_path)[name]
    args = [str(path) if a == "{file}" else a for a in command]
    line = one_error_line(quadfmu(*args, cwd=tmp_path), 2)
    assert line.startswith(f"quadfmu: error: {path}: ") and words in line, line
    assert not (tmp_path / "p").exists()  # paper wrote nothing


def test_libcosim_is_given_no_damaged_ssp(tmp_path):
    from quadfmu.fmu import FMUFileError, system

    bogus = tmp_path / "bogus.ssp"
    bogus.write_text("not an SSP")
    with pytest.raises(FMUFileError, match="bogus.ssp: not an SSP"):
        system.run_libcosim(bogus, stop_time=0.01)


# ---- 3. endurance --param, and no prefix matching -----------------------------------------


def test_endurance_takes_param_like_the_other_commands(tmp_path):
    run = quadfmu("endurance", "--param", "m=1.2", "--param", "capacity=3000", "--step", "0.5",
                  cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "hover endurance of f450 with m=1.2, capacity=3000" in run.stdout
    current = re.search(r"pack current +([\d.]+) A", run.stdout)
    usable = re.search(r"to 80 % drawn +([\d.]+) min", run.stdout)
    # docs/motors-and-battery.md: this vehicle draws 8.2 A and is 80 % drawn after 16.5 min
    # (at the default 0.1 s step; 0.5 s moves the figures by less than their last digit).
    assert current and abs(float(current[1]) - 8.2) < 0.05, run.stdout
    assert usable and abs(float(usable[1]) - 16.5) < 0.05, run.stdout


@pytest.mark.parametrize("args", [
    ["endurance", "--param-s", "f450"],  # once read as --param-set
    ["simulate", "--case", "1", "--stop", "1"],  # once read as --stop-time
    ["sweep", "--vary", "m=5%", "--out", "o", "--samp", "2"],  # once read as --samples
], ids=["endurance", "simulate", "sweep"])
def test_an_abbreviated_option_is_refused_not_guessed(tmp_path, args):
    line = one_error_line(quadfmu(*args, cwd=tmp_path), 2)
    assert "unrecognized arguments" in line and args[-2] in line


def test_every_parser_of_the_command_refuses_abbreviations():
    from quadfmu import cli

    for command in (None, "simulate", "sweep", "view"):
        parser = cli.build_parser(command)
        (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        parsers = [parser, *sub.choices.values()]
        assert [p.prog for p in parsers if p.allow_abbrev] == []


# ---- 4. no fmpy warnings about inputs the user did not give ------------------------------


def test_an_interpolated_input_file_prints_no_missing_input_warnings(tmp_path):
    (tmp_path / "rpm.csv").write_text('"time","n1","n2","n3","n4"\n'
                                      "0,3760,3760,3760,3760\n1,3760,3759,3760,3761\n")
    run = quadfmu("simulate", "--input-file", "rpm.csv", "--stop-time", "1", "--output",
                  "run.csv", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "missing input" not in run.stdout + run.stderr
    assert "Warning" not in run.stdout + run.stderr


# ---- 5. a missing extra is named, in the form that fits the installation -----------------


def _without(tmp_path: Path, *modules: str) -> dict:
    """The environment of a Python in which importing `modules` fails, as if they were not
    installed: a sitecustomize puts None in sys.modules for each (import then raises
    ModuleNotFoundError), before quadfmu is imported."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(textwrap.dedent(f"""\
        import sys
        for name in {list(modules)!r}:
            sys.modules[name] = None
        """))
    path = os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])
    return {**os.environ, "PYTHONPATH": path}


CHECKOUT_HINT = f"pip install -e '{REPO}["  # run from another folder than the checkout


@pytest.mark.parametrize(("args", "blocked", "words"), [
    (["sweep", "--vary", "m=5%", "--samples", "2", "--case", "2", "--out", "o"], ["pandas"],
     "quadfmu sweep needs the sweep extra (ModuleNotFoundError: import of pandas halted"),
    (["sweep", "--help"], ["pyarrow"], "quadfmu sweep needs the sweep extra"),
    (["view", "--case", "2"], ["viser"], "quadfmu view needs the viewer extra"),
    (["view", "run.csv", "--export", "run.html"], ["rerun"], "quadfmu view needs the viewer"),
    (["simulate", "--case", "1", "--stop-time", "0.1", "--rrd", "r.rrd"], ["rerun"],
     "--rrd needs the viewer extra"),
], ids=["sweep", "sweep-help", "view", "view-export", "simulate-rrd"])
def test_a_missing_extra_is_named_with_the_command_that_installs_it(tmp_path, args, blocked,
                                                                    words):
    run = quadfmu(*args, cwd=tmp_path, env=_without(tmp_path, *blocked))
    line = one_error_line(run, 1)
    extra = "sweep" if args[0] == "sweep" else "viewer"
    assert words in line and f"{CHECKOUT_HINT}{extra}]'" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]  # nothing written


def test_an_installed_wheel_is_told_to_install_the_extra_from_the_index(monkeypatch, capsys,
                                                                         tmp_path):
    from quadfmu import cli, extras
    from quadfmu import fmu as fmu_module

    # What a wheel has: quadfmu/_artefacts/ with its manifest (quadfmu.fmu.installed_dir).
    monkeypatch.setattr(fmu_module, "installed_dir", lambda: tmp_path)
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if not installed
    assert extras.install_command("sweep") == "pip install 'quadfmu[sweep]'"
    assert cli.main(["sweep", "--vary", "m=5%", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "needs the sweep extra" in err and "pip install 'quadfmu[sweep]'" in err, err


# ---- 6. a file that cannot be written -----------------------------------------------------


@pytest.mark.parametrize(("args", "named"), [
    (["simulate", "--case", "1", "--stop-time", "0.1", "--output", "/proc/run.csv"],
     "/proc/run.csv"),
    (["simulate", "--case", "1", "--stop-time", "0.1", "--plot", "/proc/plots"], "/proc/plots"),
    (["paper", "--out", "/proc/paper-out"], "/proc/paper-out"),
], ids=["output", "plot", "paper"])
def test_a_write_failure_names_the_users_file_and_exits_1(tmp_path, args, named):
    # /proc takes no new files, not even from root (the tests may run as root, for whom
    # a read-only mode is no obstacle).
    line = one_error_line(quadfmu(*args, cwd=tmp_path), 1)
    assert line.startswith(f"quadfmu: error: cannot write {named}: "), line
    assert ".part" not in line and ".tmp" not in line and ".partial" not in line


# ---- 7. an interrupted paper run leaves the folder as it was -----------------------------


def test_an_interrupted_paper_run_leaves_nothing_half_written_and_says_so(
        tmp_path, monkeypatch, capsys, fmu_path):
    from quadfmu import cli
    from quadfmu.report import report

    drawn = []
    draw = report.paper_figure

    def interrupted_at_the_third(number, results):
        if len(drawn) == 2:
            raise KeyboardInterrupt
        drawn.append(number)
        return draw(number, results)

    monkeypatch.setattr(report, "paper_figure", interrupted_at_the_third)
    old = tmp_path / "old"
    old.mkdir()
    (old / "report.md").write_text("the last run's report\n")
    (old / "notes.txt").write_text("mine\n")
    for out in (tmp_path / "new", old):
        drawn.clear()
        assert cli.main(["paper", "--out", str(out), "--fmu", str(fmu_path)]) == 130
        err = capsys.readouterr().err
        assert f"interrupted: nothing was written to {out}" in err, err
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in old.iterdir()) == ["notes.txt", "report.md"]
    assert (old / "report.md").read_text() == "the last run's report\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]  # no temporary folder left


# ---- 8. --help and --version import nothing heavy -----------------------------------------

HEAVY = ("numpy", "scipy", "matplotlib", "fmpy", "pandas", "pyarrow", "dask", "viser", "rerun")


@pytest.mark.parametrize("argv", [None, ["--help"], ["--version"]],
                         ids=["import", "help", "version"])
def test_the_command_starts_without_importing_heavy_modules(tmp_path, argv):
    # What is imported, not how long it takes: a time would fail on a busy machine. scipy
    # and matplotlib alone took 1-6 s to import there (issue 24).
    run_main = "" if argv is None else textwrap.dedent(f"""\
        import contextlib, io
        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
            quadfmu.cli.main({argv!r})
        """)
    code = "import sys\nimport quadfmu.cli\n" + run_main + textwrap.dedent(f"""\
        print(sorted({{m.split(".")[0] for m in sys.modules}} & {set(HEAVY)!r}))
        """)
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]", run.stdout


def test_the_lazy_package_still_has_every_name_it_exports():
    import quadfmu

    assert [name for name in quadfmu.__all__ if not hasattr(quadfmu, name)] == []
    assert quadfmu.batch.__name__ == "quadfmu.batch"  # a submodule, as an attribute
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        quadfmu.simulat  # noqa: B018


# ---- 9. a NaN in a CSV to view ------------------------------------------------------------


def test_view_export_of_a_csv_with_a_nan_names_its_column_and_row(tmp_path):
    pytest.importorskip("viser", reason="viser is in the 'viewer' extra")
    (tmp_path / "resnan.csv").write_text('"time","X","Y","Z","phi","theta","psi"\n'
                                         "0,0,0,0,0,0,0\n0.1,nan,0,0,0,0,0\n")
    run = quadfmu("view", "resnan.csv", "--export", "x.html", cwd=tmp_path)
    assert run.returncode == 2, (run.stdout, run.stderr)
    assert "resnan.csv, line 3, column 2 (X): not a finite number: 'nan'" in run.stderr
    assert not (tmp_path / "x.html").exists()


def test_a_result_with_a_nan_in_its_pose_is_not_drawn():
    import numpy as np

    from quadfmu.viewer.trajectory import Trajectory, TrajectoryError

    z = np.array([0.0, 1.0, np.inf, np.nan])
    with pytest.raises(TrajectoryError, match=r"'Z' is inf at sample 3 \(t = 0.2 s\) and 1 "):
        Trajectory(np.arange(4) * 0.1, {"X": np.zeros(4), "Y": np.zeros(4), "Z": z,
                                        "phi": np.zeros(4), "theta": np.zeros(4),
                                        "psi": np.zeros(4)})


# ---- 10. the libcosimpy snippet of docs/control.md, as it is written there ----------------


def doc_snippet(path: Path, marker: str) -> str:
    """The ```python block that follows the line `marker` in a doc."""
    text = path.read_text(encoding="utf-8")
    after = text.split(marker, 1)[1]
    return after.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_libcosim_snippet_of_the_docs_runs_quietly_and_flies(tmp_path, hover_ssp_path):
    pytest.importorskip("libcosimpy")
    code = doc_snippet(REPO / "docs" / "control.md", "<!-- tested: libcosimpy snippet -->")
    (tmp_path / "dist").mkdir()
    shutil.copyfile(hover_ssp_path, tmp_path / "dist" / "QuadHover.ssp")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    # Without the log level, libcosim and the FMUs' trace print about 4000 lines.
    assert run.stderr.count("\n") < 5, run.stderr[-2000:]
    (line,) = run.stdout.strip().splitlines()
    X, Z = (float(v) for v in re.findall(r"[XZ] = (-?[\d.]+) m", line))
    # The fixture's SSP flies to X_ref = Z_ref = 1 m, within 2 cm by 5 s (docs/control.md).
    assert abs(X - 1.0) < 0.02 and abs(Z - 1.0) < 0.02, line
