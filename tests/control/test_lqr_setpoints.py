"""The LQR holds any setpoint change (issue 23): settled at a hover point, told to go 1, 2, 5
or 20 m along any axis or several at once, it flies there at its cruise speeds with the tilt
of a small step, in quadfmu.control, in QuadController.fmu around Quadcopter.fmu and in
QuadClosedLoop.fmu. Before the reference shaping (docs/control.md, "Any setpoint") a 2 m
jump pitched it past 1 rad and it tumbled."""

from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmu_driver import fmi2_slave

import quadfmu
from quadfmu.control import LQR, CruiseSpeeds, Setpoint
from quadfmu.errors import OptionError
from quadfmu.fmu.system import RPM_NAMES, STATE_NAMES

H = 0.01  # the controller's 100 Hz communication step
CRUISE = CruiseSpeeds()
# Bounds on the way. The tilt peaks at the start, 20.3 deg for a horizontal jump of any size
# (the cut-back error is the same): 25 deg leaves room for the combined moves (20.8 seen); the
# unshaped LQR reached 68 deg (1.18 rad) on 2 m. The speeds overshoot the cruise speeds by
# under 10 % (1.09 and 0.53 m/s seen): 25 % allows for that, and a lost vehicle is far past.
MAX_TILT = math.radians(25.0)
MAX_SPEED_XY = 1.25 * CRUISE.horizontal
MAX_SPEED_Z = 1.25 * CRUISE.vertical
# Within 1 cm at the end: the flights last 6 s beyond the cruise (the slowest pole settles
# within 1 cm from 10 cm in under 2 s), and they end at 1e-13 m.
REACHED = 0.01


def _cases():
    """(start, goal) pairs of (X, Y, Z, psi): each distance along +X, -X, +Y, -Y, +Z, -Z and
    along all three at once with a yaw change, the issue's combined change, and a move with
    a yaw change of 3 rad."""
    cases = []
    for d in (1.0, 2.0, 5.0, 20.0):
        hover = (0.0, 0.0, 1.0, 0.0)
        for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1)):
            goal = list(hover)
            goal[axis] += sign * d
            cases.append((hover, tuple(goal)))
        cases.append(((0.0, 0.0, 1.0 + d, 0.0), hover))  # -Z
        cases.append((hover, (d, -d, 1.0 + d, 1.0)))
    cases.append(((0.0, 1.0, 5.0, 0.3), (0.0, 0.0, 2.0, 0.0)))
    # Nearly turning round on the way: without the turn of the errors to the measured yaw the
    # gain pushes the wrong way until the yaw arrives (131 deg of tilt, lost 900 m away).
    cases.append(((0.0, 0.0, 1.0, 0.0), (5.0, 0.0, 1.0, 3.0)))
    return cases


CASES = _cases()


def _ids(case):
    return "{}->{}".format(*("({:g},{:g},{:g},{:g})".format(*p) for p in case))


def _flight_time(start, goal) -> float:
    """Time to cruise there, plus 6 s to settle, a whole number of steps."""
    horizontal = math.hypot(goal[0] - start[0], goal[1] - start[1]) / CRUISE.horizontal
    vertical = abs(goal[2] - start[2]) / CRUISE.vertical
    return float(math.ceil(max(horizontal, vertical)) + 6)


def _initial(start):
    return {"X": start[0], "Y": start[1], "Z": start[2], "psi": start[3]}


def _assert_held(rows, goal, what):
    tilt = np.arccos(np.clip(np.cos(rows["phi"]) * np.cos(rows["theta"]), -1.0, 1.0))
    assert np.max(tilt) < MAX_TILT, (what, math.degrees(np.max(tilt)))
    assert np.max(np.hypot(rows["Xdot"], rows["Ydot"])) < MAX_SPEED_XY, what
    assert np.max(np.abs(rows["Zdot"])) < MAX_SPEED_Z, what
    end = np.array([rows[n][-1] for n in ("X", "Y", "Z")])
    assert np.linalg.norm(end - np.array(goal[:3])) < REACHED, (what, end)
    assert abs(quadfmu.reference.wrap_angle(rows["psi"][-1] - goal[3])) < REACHED, what


def _python_flight(start, goal):
    ctrl = LQR("paper", setpoint=Setpoint(*goal))
    return quadfmu.simulate(ctrl, stop_time=_flight_time(start, goal), step=H,
                            initial=_initial(start), parameters={"formulation": 2})


@pytest.mark.parametrize("case", CASES, ids=[_ids(c) for c in CASES])
def test_python_lqr_flies_any_setpoint_change_with_bounded_tilt_and_speed(case):
    start, goal = case
    _assert_held(_python_flight(start, goal), goal, "quadfmu.control.LQR")


# The FMUs fly the same law (the C core equals the Python one to rounding in
# tests/control/test_controller_core.py); here the far and combined cases, each FMU once.
FMU_CASES = [c for c in CASES if c[1][3] != 0.0 or c[0][1] != 0.0] + \
    [((0.0, 0.0, 1.0, 0.0), (-20.0, 0.0, 1.0, 0.0))]


@pytest.mark.parametrize("case", FMU_CASES, ids=[_ids(c) for c in FMU_CASES])
def test_controller_fmu_flies_any_setpoint_change_as_quadfmu_control_does(
        fmu_path, controller_fmu_path, case):
    """QuadController.fmu around Quadcopter.fmu, the quadcopter's outputs set as the
    controller's inputs before its outputs are read (quadfmu.simulate's loop)."""
    start, goal = case
    n = round(_flight_time(start, goal) / H)
    q, qv = fmi2_slave(fmu_path, "quad")
    c, cv = fmi2_slave(controller_fmu_path, "ctrl")
    for s in (q, c):
        s.setupExperiment(startTime=0.0)
    q.setInteger([qv["formulation"]], [2])
    q.setReal([qv[k] for k in ("X", "Y", "Z", "psi")], list(start))
    c.setReal([cv[k] for k in ("X_ref", "Y_ref", "Z_ref", "psi_ref")], list(goal))
    for s in (q, c):
        s.enterInitializationMode()
        s.exitInitializationMode()
    rows = np.empty((n + 1, len(STATE_NAMES)))
    for k in range(n):
        rows[k] = q.getReal([qv[v] for v in STATE_NAMES])
        c.setReal([cv[v] for v in STATE_NAMES], list(rows[k]))
        q.setReal([qv[v] for v in RPM_NAMES], c.getReal([cv[v] for v in RPM_NAMES]))
        q.doStep(k * H, H)
        c.doStep(k * H, H)
    rows[n] = q.getReal([qv[v] for v in STATE_NAMES])
    for s in (q, c):
        s.terminate()
        s.freeInstance()
    flown = {name: rows[:, i] for i, name in enumerate(STATE_NAMES)}
    _assert_held(flown, goal, "QuadController.fmu")
    python = _python_flight(start, goal)
    # The same law in C and Python, to rounding over the whole flight (1e-12 m seen on 20 m
    # jumps); a shaping step or sign that differs moves the path by centimetres.
    for name in ("X", "Y", "Z"):
        assert np.max(np.abs(flown[name] - python[name])) < 1e-7, name


@pytest.mark.parametrize("case", FMU_CASES, ids=[_ids(c) for c in FMU_CASES])
def test_closed_loop_fmu_flies_any_setpoint_change(closed_loop_fmu_path, case):
    start, goal = case
    values = {**_initial(start), "formulation": 2,
              **dict(zip(("X_ref", "Y_ref", "Z_ref", "psi_ref"), goal, strict=True))}
    rows = fmpy.simulate_fmu(str(closed_loop_fmu_path), start_values=values,
                             stop_time=_flight_time(start, goal), step_size=H,
                             output_interval=H, output=list(STATE_NAMES))
    _assert_held(rows, goal, "QuadClosedLoop.fmu")


def test_a_small_step_is_the_unshaped_lqr():
    """Near the setpoint the error is not cut back: a 10 cm step (asking for 0.19 m/s) flies
    the LQR law on x − x_s, its horizontal errors only turned by ψ_s − ψ, computed here with
    a rotation matrix."""
    ctrl = LQR("paper", setpoint=Setpoint(X=0.1, Z=1.0))
    rows = quadfmu.simulate(ctrl, stop_time=2.0, step=H, initial={"Z": 1.0, "Ydot": 0.05},
                            parameters={"formulation": 2})
    for k in (0, 50, 199):
        x = np.array([rows[n][k] for n in STATE_NAMES])
        e = x - ctrl.model.x0
        e[0:3] = x[0:3] - (0.1, 0.0, 1.0)
        a = -x[5]  # ψ_s − ψ
        turn = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        e[0:2], e[6:8] = turn @ e[0:2], turn @ e[6:8]
        # The same products summed in another order: rounding of errors below 0.2.
        np.testing.assert_allclose(ctrl.error(x), e, rtol=0, atol=1e-15)


def test_cruise_speeds_are_checked_by_name():
    for bad in (0.0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(OptionError, match="cruise speed horizontal"):
            CruiseSpeeds(horizontal=bad)
    with pytest.raises(OptionError, match="cruise must be CruiseSpeeds"):
        LQR("paper", cruise=(1.0, 0.5))


def test_the_cruise_speeds_set_the_speed_of_a_far_flight():
    """Halve them and a 5 m move takes twice as long at half the speed."""
    slow = CruiseSpeeds(horizontal=0.5, vertical=0.25)
    ctrl = LQR("paper", setpoint=Setpoint(X=5.0, Z=1.0), cruise=slow)
    rows = quadfmu.simulate(ctrl, stop_time=8.0, step=H, initial={"Z": 1.0})
    # The cruise itself is at 0.5 m/s to within the 10 % overshoot seen above.
    assert 0.45 < np.max(rows["Xdot"]) < 0.55
    assert 3.0 < rows["X"][-1] < 4.5  # 8 s at 0.5 m/s, less the start: not there yet
