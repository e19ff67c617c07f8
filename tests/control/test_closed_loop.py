"""QuadClosedLoop.fmu: the quadcopter and its controller composed in C, one co-simulation
FMU that fmpy simulates on its own. Its controller's sample clock, and the trajectory it
shares with quadfmu.simulate, are tests/control/test_closed_loop_clock.py's."""

from __future__ import annotations

import subprocess
import sys

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

import quadfmu_build
from quadfmu.fmu import system


@pytest.fixture(scope="session")
def closed_loop_fmu(closed_loop_fmu_path):
    return closed_loop_fmu_path


def test_closed_loop_fmu_validates_and_has_the_composed_interface(closed_loop_fmu):
    assert validate_fmu(str(closed_loop_fmu)) == []
    md = read_model_description(closed_loop_fmu)
    assert md.modelExchange is None
    by = {v.name: v for v in md.modelVariables}
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert inputs == {"X_ref", "Y_ref", "Z_ref", "psi_ref", "Fx_E", "Fy_E", "Fz_E",
                      "wind_x_E", "wind_y_E", "wind_z_E", "Mx_B", "My_B", "Mz_B"}
    built = quadfmu_build.DEFAULT_OUTPUT
    quad = read_model_description(built) if built.exists() else None
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {*system.STATE_NAMES, *system.RPM_NAMES, "U1", "qw"} <= outputs
    if quad is not None:  # every output of the quadcopter, under its name
        assert {v.name for v in quad.modelVariables if v.causality == "output"} <= outputs
    # One vehicle: the quadcopter's parameters, which the controller flies with too.
    assert [v.name for v in md.modelVariables].count("m") == 1
    assert float(by["m"].start) == 1.0 and by["mode"].valueReference == 1120


def test_fmpy_simulate_flies_there(closed_loop_fmu, tmp_path):
    """The brief's command: fmpy simulate ... --start-values X_ref 1 Z_ref 1 --stop-time 8."""
    out = tmp_path / "cl.csv"
    done = subprocess.run([sys.executable, "-m", "fmpy.cli", "simulate", str(closed_loop_fmu),
                           "--start-values", "X_ref", "1", "Z_ref", "1", "--stop-time", "8",
                           "--output-file", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert abs(rows["X"][-1] - 1.0) < 0.02 and abs(rows["Z"][-1] - 1.0) < 0.02
    assert rows["time"][-1] == pytest.approx(8.0)


def test_closed_loop_rejects_a_nan_setpoint_and_a_massless_vehicle(closed_loop_fmu):
    for start, named in (({"X_ref": float("nan")}, "X_ref"), ({"m": 0.0}, "m = 0")):
        logs = []
        with pytest.raises(FMICallException):
            fmpy.simulate_fmu(str(closed_loop_fmu), start_values=start, stop_time=0.1,
                              logger=lambda *args, logs=logs: logs.append(args[-1].decode()))
        assert any(named in line for line in logs), logs
