"""The one atomic write (quadfmu.files.atomic_write) and every writer that goes through it:
a written file gets the mode a new file gets under the user's umask (not mkstemp's 0600, not
a hard-coded 0644), and a write that fails half way leaves the file that was there."""

from __future__ import annotations

import os

import numpy as np
import pytest

from quadfmu import files

# Not 022: under 022 a hard-coded 0644 (or mkstemp's 0600 then chmod 0644) would pass.
UMASK = 0o027
NEW_FILE = 0o666 & ~UMASK  # 0640
NEW_EXECUTABLE = 0o777 & ~UMASK  # 0750


@pytest.fixture
def umask_027():
    previous = os.umask(UMASK)
    try:
        yield
    finally:
        os.umask(previous)


def mode(path) -> int:
    return path.stat().st_mode & 0o777


def only(tmp_path, *names):
    """No temporary file is left beside what was written."""
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)


def test_a_new_file_gets_the_umasks_mode(tmp_path, umask_027):
    text = files.atomic_write(tmp_path / "a.txt", lambda tmp: tmp.write_text("a"))
    script = files.atomic_write(tmp_path / "run.sh", lambda tmp: tmp.write_text("#!/bin/sh\n"),
                                executable=True)
    assert (mode(text), mode(script)) == (NEW_FILE, NEW_EXECUTABLE)
    only(tmp_path, "a.txt", "run.sh")


def test_a_write_that_fails_half_way_leaves_the_old_file(tmp_path):
    target = tmp_path / "paper.toml"
    target.write_text("the old set\n")

    def crash(tmp):
        tmp.write_text("half of the new ")
        raise KeyboardInterrupt  # as Ctrl-C in the middle of the write

    with pytest.raises(KeyboardInterrupt):
        files.atomic_write(target, crash)
    assert target.read_text() == "the old set\n"
    only(tmp_path, "paper.toml")


def test_write_text_atomically_replaces_a_file_with_the_umasks_mode(tmp_path, umask_027):
    # What calibration.py --write (parameter_sets/paper.toml) and report.py write with.
    from quadfmu.report import calibration, report

    assert calibration.write_text_atomically is files.write_text_atomically
    assert report.write_text_atomically is files.write_text_atomically
    target = tmp_path / "paper.toml"
    target.write_text("old")
    target.chmod(0o600)  # replaced, not rewritten in place: the new file's mode is the umask's
    files.write_text_atomically(target, "m = 1.0\n")
    assert target.read_bytes() == b"m = 1.0\n" and mode(target) == NEW_FILE
    only(tmp_path, "paper.toml")


def test_a_result_csv_and_its_metadata_get_the_umasks_mode(tmp_path, umask_027):
    from quadfmu.fmu.result import Result, read_csv

    result = Result(np.array([0.0, 0.5]), {"Z": np.array([0.0, -1.25])}, units={"Z": "m"})
    out = result.to_csv(tmp_path / "run.csv") or tmp_path / "run.csv"
    assert mode(tmp_path / "run.csv") == NEW_FILE
    assert mode(tmp_path / "run.csv.json") == NEW_FILE
    assert read_csv(out)["Z"].tolist() == [0.0, -1.25]
    only(tmp_path, "run.csv", "run.csv.json")


def test_a_png_gets_the_umasks_mode(tmp_path, umask_027):
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from quadfmu.report.plots import save_png

    figure = Figure()
    figure.subplots().plot([0, 1], [0, 1])
    path = save_png(figure, tmp_path / "f.png", dpi=20)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and mode(path) == NEW_FILE
    only(tmp_path, "f.png")


def test_an_ssp_gets_the_umasks_mode_and_a_failed_one_leaves_the_old(
        tmp_path, fmu_path, controller_fmu_path, umask_027, monkeypatch):
    pytest.importorskip("pyssp_standard")
    from quadfmu.fmu import system

    target = tmp_path / "QuadHover.ssp"
    system.write_hover_ssp(target, quadcopter_fmu=fmu_path, controller_fmu=controller_fmu_path)
    assert mode(target) == NEW_FILE  # was forced to 0644 after mkstemp
    before = target.read_bytes()

    def crash(archive, out):
        out.write_bytes(b"PK half an archive")
        raise OSError(28, "No space left on device", str(out))

    monkeypatch.setattr(system, "_rezip_reproducibly", crash)
    with pytest.raises(files.FileWriteError, match=f"cannot write {target}: No space"):
        system.write_hover_ssp(target, quadcopter_fmu=fmu_path,
                               controller_fmu=controller_fmu_path)
    assert target.read_bytes() == before
    only(tmp_path, "QuadHover.ssp")


def test_a_rerun_recording_gets_the_umasks_mode_and_a_failed_one_leaves_the_old(
        tmp_path, umask_027, monkeypatch):
    pytest.importorskip("rerun", reason="rerun is in the 'viewer' extra")
    from quadfmu.viewer import rerun_export

    t = np.linspace(0.0, 0.1, 11)
    run = {"time": t, "X": t, "Y": 0 * t, "Z": -t, "phi": 0 * t, "theta": 0 * t,
           "psi": 0 * t}
    target = tmp_path / "run.rrd"
    rerun_export.write_rrd(run, target)
    assert mode(target) == NEW_FILE and target.stat().st_size > 0
    before = target.read_bytes()

    def fail(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rerun_export.rr.Scalars, "columns", fail)
    with pytest.raises(RuntimeError, match="disk full"):
        rerun_export.write_rrd(run, target)
    assert target.read_bytes() == before
    only(tmp_path, "run.rrd")
