"""QuadClosedLoop.fmu's controller clock: any communication step, and how long a period flies.

    python build_fmu.py && python examples/closed_loop_period.py

First the take-off to X_ref = Z_ref = 1 m (fmpy, 20 s) at communication steps from
10 ms to 1 s, with the default controller_period of 10 ms: the same end point at each. Then
each controller (LQR, cascaded PID) sampled at periods around its stability limit, from a
0.01 m/s nudge at hover for 40 s: the largest pitch over 5-10 s and over 35-40 s, and their
ratio. A loop that settles ends orders of magnitude below where it was; one that does not
grows, or swings on at a tenth of a radian with its rotors saturating. Beside the LQR,
the spectral radius of its hover loop sampled with a zero-order hold, x_k+1 = (Phi - Gamma K)
x_k, whose crossing of 1 (at 0.109 s) the flights confirm. The periods beyond 0.1 s are
flown by a build whose controller_period allows up to 1 s (the FMU refuses them).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import fmpy
import numpy as np
import scipy.linalg

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import quadfmu_build  # noqa: E402
from quadfmu.control import LQR  # noqa: E402
from quadfmu.fmu import fmu_path  # noqa: E402

PERIODS = {1: (0.1, 0.105, 0.108, 0.11, 0.112), 2: (0.12, 0.125, 0.13, 0.135, 0.14)}
STEPS = (0.01, 0.02, 0.04, 0.05, 0.1, 0.5, 1.0)


def sampled_lqr_radius(period: float) -> float:
    """Spectral radius of the paper set's LQR hover loop sampled and held every period."""
    ctrl = LQR("paper")
    A, B, K = ctrl.model.A, ctrl.model.B, ctrl.K
    nx, nu = B.shape
    block = np.zeros((nx + nu, nx + nu))
    block[:nx, :nx], block[:nx, nx:] = A * period, B * period
    held = scipy.linalg.expm(block)
    return float(max(abs(np.linalg.eigvals(held[:nx, :nx] - held[:nx, nx:] @ K))))


def unbounded_build(folder: Path) -> Path:
    """QuadClosedLoop.fmu with controller_period's bound raised to 1 s, to fly past it."""
    tables = {}
    for source in (quadfmu_build.CLOSED_LOOP_TOML, quadfmu_build.MODEL_TOML,
                   quadfmu_build.CONTROLLER_TOML):
        tables[source] = folder / source.parent.name / source.name  # the layout compose reads
        tables[source].parent.mkdir(exist_ok=True)
        tables[source].write_text(source.read_text(encoding="utf-8"), encoding="utf-8")
    table = tables[quadfmu_build.CLOSED_LOOP_TOML]
    text = table.read_text(encoding="utf-8")
    table.write_text(text.replace("max = 0.1\n", "max = 1.0\n"), encoding="utf-8")
    return quadfmu_build.build(folder / "QuadClosedLoop.fmu", model_toml=table)


def main() -> None:
    fmu = str(fmu_path("QuadClosedLoop"))  # built first in a fresh checkout
    print("communication step | X, Z at 20 s (controller_period 10 ms)")
    for h in STEPS:
        r = fmpy.simulate_fmu(fmu, start_values={"X_ref": 1.0, "Z_ref": 1.0}, stop_time=20.0,
                              output_interval=h, output=["X", "Z"])
        print(f"{h:6g} s | {r['X'][-1]:.6f}, {r['Z'][-1]:.6f}")

    with tempfile.TemporaryDirectory() as tmp:
        wide = str(unbounded_build(Path(tmp)))
        print("\nmode | controller_period | max |theta| 5-10 s | 35-40 s | ratio | LQR radius")
        for mode, periods in PERIODS.items():
            for period in periods:
                r = fmpy.simulate_fmu(wide, start_values={
                    "mode": mode, "controller_period": period, "Z": 1.0, "Z_ref": 1.0,
                    "Xdot": 0.01}, stop_time=40.0, output_interval=0.5, output=["theta"])
                t, theta = r["time"], np.abs(r["theta"])
                early, late = theta[(t >= 5) & (t < 10)].max(), theta[t >= 35].max()
                radius = f"{sampled_lqr_radius(period):.4f}" if mode == 1 else ""
                print(f"{'LQR' if mode == 1 else 'PID'} | {period:g} s | {early:.2e} | "
                      f"{late:.2e} | {late / early:.3g} | {radius}")


if __name__ == "__main__":
    main()
