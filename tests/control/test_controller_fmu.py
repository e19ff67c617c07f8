"""QuadController.fmu through fmpy: its interface read back against controller.toml, bad input
refused with the variable named, and the loop it closes around Quadcopter.fmu equal to
quadfmu.simulate flying quadfmu.control's controller."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_driver import fmi2_slave
from fmu_tables import assert_variables_are_its_table

import quadfmu
import quadfmu_build
from quadfmu.control import LQR, CascadedPID, Setpoint, fmu_parameter_defaults
from quadfmu.fmu.system import RPM_NAMES, STATE_NAMES


def test_controller_fmu_validates(controller_fmu_path):
    assert validate_fmu(str(controller_fmu_path)) == []


def test_controller_interface_matches_its_table(controller_fmu_path):
    md = read_model_description(controller_fmu_path)
    assert md.modelExchange is None and md.coSimulation.modelIdentifier == "QuadController"
    assert_variables_are_its_table(md, quadfmu_build.CONTROLLER_TOML)
    got = {v.name: v for v in md.modelVariables}
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert inputs == [*STATE_NAMES, "X_ref", "Y_ref", "Z_ref", "psi_ref"]
    # Direct feedthrough, declared: every output depends on every input.
    index = {v.name: i for i, v in enumerate(md.modelVariables)}
    for out in md.outputs:
        assert {d.name for d in out.dependencies} == set(inputs), out.variable.name
    # The gains and weights are quadfmu.control's, the vehicle the paper set.
    for name, value in fmu_parameter_defaults().items():
        assert float(got[name].start) == value, name
    assert float(got["Ixx"].start) == quadfmu.linearization.vehicle("paper").Ixx
    assert index["n1"] < index["m"]


@pytest.mark.parametrize("mode, cls", [(1, LQR), (2, CascadedPID)])
def test_coupled_by_name_the_loop_equals_quadfmu_simulate(fmu_path, controller_fmu_path, mode,
                                                          cls):
    """Outputs set as inputs before the controller's outputs are read (the controller's
    direct feedthrough): no delay, the loop of quadfmu.simulate, from hover to X = Z = 1 m."""
    h, n = 0.01, 800
    q, qv = fmi2_slave(fmu_path, "quad")
    c, cv = fmi2_slave(controller_fmu_path, "ctrl")
    for s in (q, c):
        s.setupExperiment(startTime=0.0)
    q.setInteger([qv["formulation"]], [2])
    c.setInteger([cv["mode"]], [mode])
    c.setReal([cv["X_ref"], cv["Z_ref"]], [1.0, 1.0])
    for s in (q, c):
        s.enterInitializationMode()
        s.exitInitializationMode()
    X = np.empty((n + 1, 3))
    for k in range(n):
        y = q.getReal([qv[v] for v in STATE_NAMES])
        X[k] = y[:3]
        c.setReal([cv[v] for v in STATE_NAMES], y)
        q.setReal([qv[v] for v in RPM_NAMES], c.getReal([cv[v] for v in RPM_NAMES]))
        q.doStep(k * h, h)
        c.doStep(k * h, h)
    X[n] = q.getReal([qv[v] for v in ("X", "Y", "Z")])
    ref = quadfmu.simulate(cls("paper", setpoint=Setpoint(X=1.0, Z=1.0)), stop_time=n * h,
                           step=h, parameters={"formulation": 2})
    expected = np.column_stack([ref[v] for v in ("X", "Y", "Z")])
    # The C and the Python controller agree to rounding (3e-15 m seen over the flight): a
    # gain off by 1e-6 or an integrator step late shows at 1e-7 m.
    assert np.max(np.abs(X - expected)) < 1e-9
    assert abs(X[-1, 0] - 1.0) < 0.02 and abs(X[-1, 2] - 1.0) < 0.02  # it did fly there


def _refusal(controller_fmu_path, act):
    logs: list[str] = []
    c, cv = fmi2_slave(controller_fmu_path, "ctrl", logs)
    c.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException):
        act(c, cv)
    return " ".join(logs)


def test_nan_setpoint_is_refused_by_name(controller_fmu_path):
    log = _refusal(controller_fmu_path, lambda c, cv: c.setReal([cv["Z_ref"]], [float("nan")]))
    assert "Z_ref" in log and "not a finite number" in log


def test_nonpositive_mass_is_refused_by_name(controller_fmu_path):
    log = _refusal(controller_fmu_path, lambda c, cv: c.setReal([cv["m"]], [0.0]))
    assert "m = 0" in log and "out of range" in log


def test_vehicle_with_no_finite_hover_speed_is_refused_at_initialisation(controller_fmu_path,
                                                                        closed_loop_fmu_path):
    """b = 1e-320 (a positive denormal) makes m*g/(4*b) overflow: the controller's range of b
    starts at 1e-15 and refuses it when set; the closed loop takes the quadcopter's range
    (b = 0 is a vehicle without thrust) and says why when initialisation ends."""
    log = _refusal(controller_fmu_path, lambda c, cv: c.setReal([cv["b"]], [1e-320]))
    assert "b = 9.9998886718268301e-321 is out of range: it must be >= 1e-15 N.s2" in log

    def act(c, cv):
        c.setReal([cv["b"]], [1e-320])
        c.enterInitializationMode()
        c.exitInitializationMode()
    log = _refusal(closed_loop_fmu_path, act)
    assert "fmi2ExitInitializationMode" in log and "give no finite hover speed" in log
    assert "b = 9.99989e-321 N.s2" in log


def test_unknown_value_reference_is_refused(controller_fmu_path):
    log = _refusal(controller_fmu_path, lambda c, cv: c.setReal([9999], [1.0]))
    assert "unknown value reference 9999" in log


def test_wrong_call_order_is_refused(controller_fmu_path):
    log = _refusal(controller_fmu_path, lambda c, cv: c.doStep(0.0, 0.01))
    assert "fmi2DoStep may not be called in the instantiated state" in log


def test_vehicle_parameters_redesign_the_gain(controller_fmu_path):
    """A heavier vehicle: the FMU's rotor speeds are those of quadfmu.control for it."""
    c, cv = fmi2_slave(controller_fmu_path, "ctrl")
    c.setupExperiment(startTime=0.0)
    c.setReal([cv["m"], cv["Ixx"]], [1.4, 0.02])
    c.setReal([cv["Z_ref"], cv["psi_ref"]], [1.0, 0.5])
    c.enterInitializationMode()
    c.exitInitializationMode()
    got = c.getReal([cv[v] for v in RPM_NAMES])
    params = dict(quadfmu.parameters.load("paper").values(), m=1.4, Ixx=0.02)
    expected = LQR(params, setpoint=Setpoint(Z=1.0, psi=0.5))(0.0, dict.fromkeys(STATE_NAMES, 0.0))
    assert np.allclose(got, expected, rtol=0.0, atol=1e-9)  # rounding, as in the core tests
