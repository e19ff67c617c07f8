"""benchmarks/run.py, the command docs/benchmarks.md tells users to run, still runs: its quick
form exercises every row (with smaller sizes), including the ones that reach into quadfmu's
private FMU-instance helpers, which a move inside the package can break silently."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_benchmark_table_runs_and_prints_every_row():
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick"],
                         capture_output=True, text=True, cwd=ROOT,
                         timeout=900)  # ~25 s alone; generous for a loaded CI machine
    assert run.returncode == 0, run.stderr[-3000:]
    table = [line for line in run.stdout.splitlines() if line.startswith("| ")]
    rows = {line.split("|")[1].strip() for line in table[2:]}
    # One row per way of running the model: the FMU, its C share, the oracle, the batch core.
    assert any(r.startswith("quadfmu.simulate") for r in rows), rows
    assert any("inside the FMU's C code" in r for r in rows), rows
    assert any(r.startswith("numpy reference model") for r in rows), rows
    assert any(r.startswith("batch:") for r in rows), rows
    # The Euler angles' timer is C beside the library: built and run where it can be (gcc,
    # glibc's libmvec and AVX2: the development machine and CI), and its bits checked.
    euler = [line for line in table if line.startswith("| Euler angles")]
    assert euler, rows
    cpuinfo = Path("/proc/cpuinfo")
    if sys.platform == "linux" and cpuinfo.is_file() and " avx2 " in cpuinfo.read_text():
        assert "not measured" not in euler[0] and "(ours in 0)" in euler[0], euler
