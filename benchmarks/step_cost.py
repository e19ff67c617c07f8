"""What a doStep costs: RK4 sub-steps per second of the co-simulation FMUs, for
docs/fmu-robustness.md's "What a step costs".

    python benchmarks/step_cost.py [--substeps N]

Each FMU (dist/Quadcopter.fmu, dist/fmi3/Quadcopter.fmu, and QuadClosedLoop.fmu built into a
temporary folder) takes doStep(0, N * internal_step) of N sub-steps (default 100 000) at
the default internal_step of 1 ms, best of three; printed with the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from fmu_any import Fmu  # noqa: E402

import quadfmu_build  # noqa: E402
from quadfmu.fmu import ensure_fmu, ensure_fmu3  # noqa: E402

INTERNAL_STEP = 1e-3  # the default of model.toml


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def seconds_per_substep(path: Path, n: int) -> float:
    best = float("inf")
    for _ in range(3):
        f = Fmu(path)
        assert f.initialize(), f.last_error()
        start = time.perf_counter()
        assert f.step(n * INTERNAL_STEP), f.last_error()
        best = min(best, time.perf_counter() - start)
        f.free()
    return best / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--substeps", type=int, default=100_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        loop = quadfmu_build.build(Path(tmp) / "QuadClosedLoop.fmu",
                               model_toml=quadfmu_build.CLOSED_LOOP_TOML)
        fmus = {"Quadcopter (FMI 2.0)": ensure_fmu(), "Quadcopter (FMI 3.0)": ensure_fmu3(),
                "QuadClosedLoop (FMI 2.0)": loop}
        print(f"{cpu_name()}, {os.cpu_count()} cores, "
              f"load average {os.getloadavg()[0]:.1f} at the start")
        for name, path in fmus.items():
            s = seconds_per_substep(path, args.substeps)
            print(f"{name:26} {1 / s / 1e6:6.2f} million sub-steps/s: doStep(0, 1e4) takes "
                  f"{1e7 * s:5.1f} s, the cap of 1e8 sub-steps {1e8 * s:6.1f} s")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
