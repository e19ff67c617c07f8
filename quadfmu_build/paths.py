"""Where the build reads from and writes to by default: the source tree's fmu_src/ (a folder
per model with its table, core/, glue/, batch/), the paper's parameter set, and dist/."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FMU_SRC = ROOT / "fmu_src"
# The folders every model's sources are found in after its own: the core (no FMI) and the
# glue; the batch library's, beside the core.
CORE = FMU_SRC / "core"
GLUE = FMU_SRC / "glue"
BATCH = FMU_SRC / "batch"
MODEL_TOML = FMU_SRC / "Quadcopter" / "model.toml"
PAPER_SET = ROOT / "quadfmu" / "parameter_sets" / "paper.toml"
CONVENTIONS = ROOT / "docs" / "conventions.md"  # carried in every FMU's documentation
DIST = ROOT / "dist"
DEFAULT_OUTPUT = DIST / "Quadcopter.fmu"
# The second model on the same glue and table machinery: the controllers (docs/control.md).
CONTROLLER_TOML = FMU_SRC / "QuadController" / "controller.toml"
CONTROLLER_OUTPUT = DIST / "QuadController.fmu"
CLOSED_LOOP_TOML = FMU_SRC / "QuadClosedLoop" / "closedloop.toml"
CLOSED_LOOP_OUTPUT = DIST / "QuadClosedLoop.fmu"
# The estimator (docs/estimation.md): QuadSensors.fmu's outputs in, the estimated pose out.
ESTIMATOR_TOML = FMU_SRC / "QuadEstimator" / "estimator.toml"
ESTIMATOR_OUTPUT = DIST / "QuadEstimator.fmu"
SENSORS_TOML = FMU_SRC / "QuadSensors" / "sensors.toml"
# The FMI 3.0 FMU: the same model identifier, so it lives in a folder of its own.
DEFAULT_OUTPUT_FMI3 = DIST / "fmi3" / "Quadcopter.fmu"


def user_cache(name: str) -> Path:
    """A folder of the user's cache (XDG_CACHE_HOME, else ~/.cache): what outlives a build,
    such as zig's compiled runtimes and the suite's compiled libraries."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / name
