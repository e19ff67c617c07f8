"""`quadfmu sweep` as a user runs it: the command is wired, writes its table, names bad
input in one line."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path

import pytest

import quadfmu as quadfmu_api

pd = pytest.importorskip("pandas")


def quadfmu(*args, cwd):
    return subprocess.run([sys.executable, "-m", "quadfmu", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=180)


def test_sweep_command_writes_one_row_per_flight(tmp_path):
    run = quadfmu("sweep", "--vary", "m=5%", "--samples", "20", "--case", "2", "--case", "3",
                  "--stop-time", "2", "--out", "out", "--no-progress", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    table = pd.read_parquet(tmp_path / "out" / "summary.parquet")
    assert len(table) == 40  # 20 draws x 2 cases
    assert table["m"].between(0.95 * 1.0, 1.05 * 1.0).all()


def test_sweep_bad_rule_is_one_line_naming_it(tmp_path):
    run = quadfmu("sweep", "--vary", "mass=5%", "--samples", "3", "--out", "out",
                  cwd=tmp_path)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadfmu: error:") and "mass" in lines[0]
    assert "Traceback" not in run.stderr


def test_sweep_speaks_simulates_words_and_still_reads_its_old_ones(tmp_path):
    (tmp_path / "heavy.toml").write_text(
        (Path(quadfmu_api.__file__).parent / "parameter_sets" / "paper.toml").read_text()
        .replace("value = 1.0,", "value = 1.2,", 1).replace('name = "paper"', 'name = "heavy"'))
    tables = {}
    for name, words in {
        "simulate's": ["--rpm", "3760", "3759", "3760", "3761", "--formulation", "hybrid",
                       "--param-set", "heavy.toml"],
        "old": ["--rpm", "3760,3759,3760,3761", "--formulation", "2",
                "--param-set", "heavy.toml"],
    }.items():
        run = quadfmu("sweep", *words, "--vary", "Jtp=0,4e-5", "--stop-time", "1",
                      "--no-progress", "--out", name, cwd=tmp_path)
        assert run.returncode == 0, run.stderr
        tables[name] = pd.read_parquet(tmp_path / name / "summary.parquet")
    pd.testing.assert_frame_equal(tables["simulate's"], tables["old"], check_exact=True)
    row = tables["old"].iloc[0]
    assert (row["n1"], row["n2"], row["n3"], row["n4"]) == (3760, 3759, 3760, 3761)
    manifest = json.loads((tmp_path / "old" / "manifest.json").read_text())
    assert manifest["identity"]["spec"]["formulation"] == 2
    assert manifest["identity"]["base"]["m"] == 1.2  # the file's mass, not the paper's


def test_sweep_and_simulate_share_one_default_stop_time():
    from quadfmu.sweep import SweepSpec

    simulate_default = inspect.signature(quadfmu_api.simulate).parameters["stop_time"].default
    assert SweepSpec().stop_time == simulate_default == 5.0  # the FMU's default experiment


def test_sweep_rpm_of_the_wrong_length_is_one_line(tmp_path):
    run = quadfmu("sweep", "--rpm", "3760", "3760", "--out", "out", cwd=tmp_path)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "give four rotor speeds" in lines[0]
