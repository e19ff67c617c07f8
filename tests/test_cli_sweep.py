"""`quadfmu sweep` as a user runs it: the command is wired, writes its table, names bad
input in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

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
