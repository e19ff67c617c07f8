"""Rotors done right (issue 15): the gyroscopic sign of eq. (14) tested by physics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_driver import Slave

from quadfmu.model import parameters
from quadfmu.model import reference as ref

PAPER = parameters.load("paper").values()
W = math.pi / 30  # rad/s per rpm

# Torque-free: no thrust, no drag torque, no gravity; rotors at unequal constant speeds
# (Omega = -2·760 rpm) and a body tumbling about all three axes.
TORQUE_FREE = dict(b=0.0, d=0.0, g=0.0, Izz=0.025)
RPM = (3760.0, 3000.0, 3760.0, 3000.0)
TUMBLE = dict(phi=0.2, theta=-0.1, psi=0.5, p=0.9, q=-0.6, r=0.4)
SPIN = np.array(ref.ROTOR_SPIN)


def angular_momentum_E(quat, omega_B, inertia, h):
    """R·(I·ω_B + h·e_z) for rows of quaternions and body rates."""
    L_B = omega_B * inertia
    L_B[:, 2] += h
    R = ref.rotation_from_quaternion(quat)
    return np.einsum("kij,kj->ki", R, L_B)


def fmu_angular_momentum_drift(fmu_path, gyro_form):
    s = Slave(fmu_path).initialize(gyro_form=gyro_form, **TORQUE_FREE, **TUMBLE)
    s.rpm(*RPM)
    rows = s.run(10.0, 0.01, ["qw", "qx", "qy", "qz", "p", "q", "r"])
    s.free()
    quat = np.column_stack([rows[k] for k in ("qw", "qx", "qy", "qz")])
    omega_B = np.column_stack([rows[k] for k in ("p", "q", "r")])
    inertia = np.array([PAPER["Ixx"], PAPER["Iyy"], TORQUE_FREE["Izz"]])
    h = PAPER["Jtp"] * float(SPIN @ (np.array(RPM) * W))  # the spins of eq. (20)
    L = angular_momentum_E(quat, omega_B, inertia, h)
    return np.max(np.abs(L - L[0])) / np.linalg.norm(L[0])


def test_consistent_gyroscopic_torque_conserves_angular_momentum(fmu_path):
    # RK4 at 1 ms on rates of about 1 rad/s keeps |L| to ~1e-13 over 10 s; the 1e-9.
    assert fmu_angular_momentum_drift(fmu_path, 1) < 1e-9


def test_printed_gyroscopic_torque_does_not_conserve_angular_momentum(fmu_path):
    # The printed sign adds 2·Jtp·Omega·|omega_B| ~ 1e-2 N.m to a |L| of about 0.02 N.m.s:
    # the drift is of order 1, far above 1e-3.
    assert fmu_angular_momentum_drift(fmu_path, 2) > 1e-3


@pytest.mark.parametrize("gyro_form", [1, 2])
def test_reference_model_conserves_angular_momentum_only_with_form_1(gyro_form):
    P = ref.Parameters.from_dict({**PAPER, **TORQUE_FREE, "gyro_form": gyro_form})
    out = ref.simulate(RPM, P, stop_time=10.0, step=0.05, formulation="rotation",
                       initial=TUMBLE)
    quat = np.column_stack([out[k] for k in ("qw", "qx", "qy", "qz")])
    omega_B = np.column_stack([out[k] for k in ("p", "q", "r")])
    h = ref.rotor_angular_momentum(ref.omega_from_rpm(RPM), P.Jtp, 1)
    L = angular_momentum_E(quat, omega_B, np.array([P.Ixx, P.Iyy, P.Izz]), h)
    drift = np.max(np.abs(L - L[0])) / np.linalg.norm(L[0])
    if gyro_form == 1:
        assert drift < 1e-9  # as in the FMU test: RK4 at 1 ms leaves ~1e-13
    else:
        assert drift > 1e-3  # as in the FMU test: a drift of order 1


# ---- motors and battery (input_mode 2) ----------------------------------------------------

MOTOR = dict(Kv=920.0, R_m=0.1, i_0=0.5, cells=3, R_batt=0.02, capacity=2200.0)
KV_SI = MOTOR["Kv"] * W  # rad/s per V
THROTTLE_NAMES = ["throttle1", "throttle2", "throttle3", "throttle4"]
ELECTRIC = ["n1_actual", "n2_actual", "n3_actual", "n4_actual", "i1", "i2", "i3", "i4",
            "V_batt", "I_batt", "SoC", "P_batt", "U1", "U4"]


def motorised(fmu_path, throttle, **start):
    values = {**MOTOR, **dict(zip(THROTTLE_NAMES, throttle, strict=True)), **start}
    return Slave(fmu_path).initialize(input_mode=2, Z=100.0, **values)


def throttles(s, throttle):
    s.set(**dict(zip(THROTTLE_NAMES, throttle, strict=True)))


def steady_speed(V_k, d=PAPER["d"], R_m=MOTOR["R_m"], i_0=MOTOR["i_0"]):
    """The positive root of d·ω² + ω/(K_v²·R_m) − (V_k/R_m − i_0)/K_v = 0, rad/s."""
    a, c = 1.0 / (KV_SI**2 * R_m), (V_k / R_m - i_0) / KV_SI
    return (-a + math.sqrt(a * a + 4 * d * c)) / (2 * d)


def test_motor_settles_at_the_root_of_the_torque_balance(fmu_path):
    # Start settled at one throttle, step to unequal others, fly 3 s (> 30 time constants).
    s = motorised(fmu_path, [0.4] * 4, capacity=1e9)  # a pack that does not run down
    new = [0.55, 0.6, 0.5, 0.65]
    throttles(s, new)
    s.run(3.0, 0.01, ["Z"])
    n = s.getn(ELECTRIC[:4])
    V = s.get("V_batt")
    s.free()
    for k in range(4):
        expected = steady_speed(new[k] * V) / W
        # e^-30 of the step is left after 3 s; rounding of the root ~1e-16: 1e-9 is the issue's.
        assert n[k] == pytest.approx(expected, rel=1e-9), k


def test_motor_small_signal_spin_up_has_the_linearised_time_constant(fmu_path):
    # No pack resistance, a pack that does not run down: V_batt is constant, and a small
    # throttle step dt relaxes like exp(-t/tau) with J·δω' = −(1/(K_v²·R_m) + 2·d·ω0)·δω.
    t0, dt = 0.5, 1e-4
    s = motorised(fmu_path, [t0] * 4, capacity=1e9, R_batt=0.0)
    w0 = s.get("n1_actual") * W
    tau = PAPER["Jtp"] / (1.0 / (KV_SI**2 * MOTOR["R_m"]) + 2 * PAPER["d"] * w0)
    throttles(s, [t0 + dt] * 4)
    rows = s.run(5 * tau, tau / 50, ["n1_actual"])
    s.free()
    t = np.arange(len(rows["n1_actual"])) * tau / 50
    dw = np.array(rows["n1_actual"]) * W - w0
    dw_inf = steady_speed((t0 + dt) * s_V(fmu_path)) - w0
    # The step is 1e-4 of the throttle: the quadratic drag's share of the response is
    # of order dt/t0 = 2e-4 of it; RK4 at 1 ms adds ~1e-9. 1e-3 of the step bounds both.
    np.testing.assert_allclose(dw, dw_inf * (1 - np.exp(-t / tau)), rtol=0,
                               atol=1e-3 * abs(dw_inf))


def s_V(fmu_path):
    """The pack's open-circuit voltage when full: cells·OCV(1)."""
    s = Slave(fmu_path).initialize(input_mode=2, R_batt=0.0, cells=3)
    V = s.get("V_batt")
    s.free()
    return V


def test_thrust_follows_the_actual_rotor_speeds_in_mode_2(fmu_path):
    s = motorised(fmu_path, [0.5, 0.6, 0.5, 0.6])
    s.step(0.01)
    n = np.array(s.getn(ELECTRIC[:4])) * W
    U1, U4 = s.get("U1", "U4")
    s.free()
    # Eqs. (16) and (20) on the rotor speed states: rounding of four products.
    assert U1 == pytest.approx(PAPER["b"] * np.sum(n**2), rel=1e-12)
    assert U4 == pytest.approx(PAPER["d"] * (-n[0]**2 + n[1]**2 - n[2]**2 + n[3]**2), rel=1e-9)


def simpson(y, h):
    """Composite Simpson over an even number of intervals."""
    y = np.asarray(y)
    return h / 3 * (y[0] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum() + y[-1])


def test_energy_drawn_from_the_pack_equals_losses_shaft_power_and_rotor_energy(fmu_path):
    # Throttle steps every 0.4 s (even numbers of 1 ms steps, so that Simpson's rule never
    # straddles a step), with avionics drawing 0.5 A.
    i_av = 0.5
    s = motorised(fmu_path, [0.3] * 4, i_avionics=i_av)
    h = 1e-3
    segments = [[0.5, 0.6, 0.45, 0.55], [0.3, 0.2, 0.35, 0.25], [0.7, 0.7, 0.7, 0.7],
                [0.4, 0.5, 0.6, 0.3]]
    chemical = dissipated = 0.0
    n_first = np.array(s.getn(ELECTRIC[:4])) * W
    soc_first = s.get("SoC")
    charge = 0.0
    for thr in segments:
        throttles(s, thr)
        rows = [s.getn(ELECTRIC)]  # outputs just after the throttle change
        for _ in range(400):
            s.step(h)
            rows.append(s.getn(ELECTRIC))
        a = np.array(rows)
        w, i = a[:, 0:4] * W, a[:, 4:8]
        V, I_batt = a[:, 8], a[:, 9]
        # The open-circuit voltage V + R_batt·I times the current: the chemical power.
        chemical += simpson((V + MOTOR["R_batt"] * I_batt) * I_batt, h)
        dissipated += simpson(MOTOR["R_batt"] * I_batt**2 + MOTOR["R_m"] * np.sum(i**2, axis=1)
                              + MOTOR["i_0"] * np.sum(w, axis=1) / KV_SI
                              + PAPER["d"] * np.sum(w**3, axis=1) + V * i_av, h)
        charge += simpson(I_batt, h)
        # P_batt = V_batt·I_batt, one product: rounding only.
        np.testing.assert_allclose(a[:, 11], V * I_batt, rtol=1e-12)
    n_last = np.array(s.getn(ELECTRIC[:4])) * W
    soc_last = s.get("SoC")
    s.free()
    kinetic = 0.5 * PAPER["Jtp"] * np.sum(n_last**2 - n_first**2)
    # Simpson on 1 ms samples of responses with time constants of ~40 ms: ~1e-9; RK4 ~1e-10.
    assert chemical == pytest.approx(dissipated + kinetic, rel=1e-6)
    # And the charge: dSoC/dt = -I/(3600·capacity/1000).
    assert soc_first - soc_last == pytest.approx(charge / (3.6 * MOTOR["capacity"]), rel=1e-6)


def test_empty_battery_cuts_the_motors_and_is_logged_once(fmu_path):
    s = motorised(fmu_path, [0.5] * 4, capacity=1.0, SoC_start=0.05)
    rows = s.run(2.0, 0.01, ELECTRIC)
    s.free()
    a = {k: np.array(v) for k, v in rows.items()}
    assert all(np.all(np.isfinite(v)) for v in a.values())
    assert a["SoC"][-1] == 0.0 and np.all(a["SoC"] >= 0.0)
    assert a["I_batt"][-1] == 0.0 and a["i1"][-1] == 0.0
    # The thrust fades: the rotors run down under drag and no-load friction.
    assert a["U1"][-1] < 0.05 * a["U1"][0]
    assert np.all(np.diff(a["n1_actual"][10:]) <= 0.0)
    empty = [m for _, category, m in s.messages if "battery is empty" in m]
    assert len(empty) == 1, empty


def test_mode_2_needs_a_rotor_inertia(fmu_path):
    s = Slave(fmu_path)
    assert s.raw_initialize(input_mode=2, Jtp=0.0) == 3
    assert any("Jtp > 0" in m for m in s.errors())


# ---- the Python side of input_mode 2 --------------------------------------------------------


def test_simulate_with_throttles_equals_the_batch_path_bit_for_bit():
    import quadfmu
    from quadfmu.batch import run_batch

    rng = np.random.default_rng(15)
    rows = rng.uniform(0.3, 0.5, size=(100, 4))
    start = dict(Z=5.0, p=0.2, q=-0.1)
    api = quadfmu.simulate(throttle=rows, parameter_set="f450", stop_time=1.0, step=0.01,
                           initial=start)
    batch = run_batch(throttle=rows[None], param_set="f450", stop_time=1.0, step=0.01,
                      initial=start)
    for name in ("Z", "phi", "theta", "psi", "r", "n1_actual", "n4_actual", "i2", "V_batt",
                 "I_batt", "SoC", "P_batt", "U1", "U4"):
        np.testing.assert_array_equal(api[name], batch[name][0], err_msg=name)


def test_throttles_outside_0_1_fail_before_the_fmu_is_touched(monkeypatch):
    import quadfmu
    from quadfmu.errors import OptionError
    from quadfmu.fmu import simulation

    def no_fmu(*args, **kwargs):
        raise AssertionError("the FMU was touched")

    monkeypatch.setattr(simulation, "ensure_fmu", no_fmu)
    with pytest.raises(OptionError, match=r"throttle3 = 1\.5 must be a throttle in \[0, 1\]"):
        quadfmu.simulate(throttle=[0.5, 0.5, 1.5, 0.5])
    with pytest.raises(OptionError, match=r"throttle2 = -0\.1 in row 7"):
        rows = np.full((500, 4), 0.4)
        rows[7, 1] = -0.1
        quadfmu.simulate(throttle=rows)
    with pytest.raises(OptionError, match="not both"):
        quadfmu.simulate([3760.0] * 4, throttle=[0.5] * 4)
    with pytest.raises(OptionError, match="input_mode = 2 takes throttles"):
        quadfmu.simulate([3760.0] * 4, parameters={"input_mode": 2})


def test_inverse_motor_model_undoes_the_fmus_steady_state():
    import quadfmu
    from quadfmu.model.motors import throttle_for_speed

    throttle = [0.3, 0.45, 0.6, 0.75]
    r = quadfmu.simulate(throttle=throttle, parameter_set="f450", stop_time=0.1,
                         initial={"Z": 50.0})
    n = [r[f"n{k}_actual"][0] for k in range(1, 5)]  # the rotors start settled
    back = throttle_for_speed(n, r["V_batt"][0], "f450")
    # The start is settled to the last bit by a fixed-point iteration: rounding only.
    np.testing.assert_allclose(back, throttle, rtol=1e-12)


@pytest.mark.parametrize("controller", ["LQR", "CascadedPID"])
def test_controllers_fly_input_mode_2_through_the_inverse_motor_model(controller):
    import quadfmu
    from quadfmu import control

    ctrl = control.Throttled(getattr(control, controller)(
        "f450", setpoint=control.Setpoint(X=0.5, Z=1.0)), "f450")
    r = quadfmu.simulate(throttle=ctrl, parameter_set="f450", stop_time=10.0)
    # The same 2 cm as the closed-loop tests of input_mode 1: the motors' ~30 ms lag slows
    # the loop but leaves it converged after 10 s.
    assert abs(r["Z"][-1] - 1.0) < 0.02 and abs(r["X"][-1] - 0.5) < 0.02
    assert r["SoC"][-1] < 1.0 and np.all(r["I_batt"] > 0.0)


def test_hover_endurance_of_the_f450_draws_the_whole_pack():
    from quadfmu.fmu.endurance import endurance
    from quadfmu.model import parameters

    e = endurance("f450", step=0.5)
    values = parameters.load("f450").values()
    # The charge delivered until empty is the capacity: I_batt runs from its start value up
    # as the pack sags (less voltage, more current for the same power), so the time to empty
    # lies between capacity/I_start and that time shrunk by the sag of V_batt (< 25 %).
    full_current_time = 3.6 * values["capacity"] / e.current_start
    assert 0.75 * full_current_time < e.empty_time < full_current_time
    assert e.usable_time < e.empty_time
    # The energy: capacity times a LiPo cell's mean open-circuit voltage (3.6-3.9 V) times
    # three cells, less the pack's own loss.
    assert 3 * 3.6 * 2.2 < e.energy < 3 * 3.9 * 2.2


def test_cli_endurance_prints_the_times(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "quadfmu", "endurance", "--param-set", "f450",
                          "--step", "0.5", "-q"], capture_output=True, text=True, cwd=tmp_path,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "to 80 % drawn" in out.stdout and "to empty" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "quadfmu", "endurance", "--param-set", "nope"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert bad.returncode == 2 and "unknown parameter set 'nope'" in bad.stderr


# ---- gyro_form through the batch path and the linearisation -------------------------------


@pytest.mark.parametrize("gyro_form", [1, 2])
def test_batch_path_flies_each_gyro_form_bit_for_bit_with_the_fmu(fmu_path, gyro_form):
    from quadfmu.batch import run_batch

    start = dict(p=0.4, q=-0.3, r=0.2)
    s = Slave(fmu_path).initialize(gyro_form=gyro_form, **start)
    s.rpm(*RPM)
    rows = s.run(1.0, 0.01, ["p", "q", "r", "phi"])
    s.free()
    batch = run_batch(rpm=RPM, stop_time=1.0, step=0.01, initial=start,
                      params={"gyro_form": gyro_form})
    for name in ("p", "q", "r", "phi"):
        np.testing.assert_array_equal(rows[name], batch[name][0], err_msg=name)


@pytest.mark.parametrize("gyro_form", [1, 2])
def test_linearisation_follows_the_gyro_form(gyro_form):
    from quadfmu.model.linearization import jacobians

    P = ref.Parameters.from_dict({**{k: PAPER[k] for k in ref.PARAMETER_UNITS},
                                  "gyro_form": gyro_form})
    x = ref.initial_state("hybrid", {"phi": 0.1, "theta": -0.2, "p": 0.5, "q": -0.4, "r": 0.3})
    u = np.array([3900.0, 3600.0, 3850.0, 3650.0])  # Omega != 0
    lin = jacobians(x, u, P, formulation="hybrid")

    def f(xv, uv):
        return ref.hybrid_derivative(xv, ref.inputs_from_rpm(uv, P), P)

    h = 1e-6
    A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(12)])
    B = np.column_stack([(f(x, u + e) - f(x, u - e)) / 2.0 for e in np.eye(4)])
    # Central differences: truncation ~h^2 f''' and rounding ~1e-16/h; for B a 1 rpm step on
    # a function quadratic in rpm is exact but for the rounding of f, ~1e-12.
    np.testing.assert_allclose(lin.A, A, rtol=0, atol=1e-8 * np.max(np.abs(A)))
    np.testing.assert_allclose(lin.B, B, rtol=0, atol=1e-8 * np.max(np.abs(B)))
    # The gyroscopic entries: dp_dot/dq = ((Iyy - Izz) r - kappa Jtp Omega)/Ixx with kappa
    # -1 for form 1 and +1 for form 2.
    Omega = float(ref.gyro_residual(ref.omega_from_rpm(u)))
    kappa = -1.0 if gyro_form == 1 else 1.0
    expected = ((P.Iyy - P.Izz) * 0.3 - kappa * P.Jtp * Omega) / P.Ixx
    assert lin.A[9, 10] == pytest.approx(expected, rel=1e-12)


def test_model_exchange_flies_input_mode_2_as_co_simulation_does(fmu_path):
    from fmpy import simulate_fmu

    start = dict(input_mode=2, throttle1=0.5, throttle2=0.55, throttle3=0.5, throttle4=0.45,
                 Z=10.0)
    names = ["n1_actual", "n2_actual", "SoC", "V_batt", "I_batt", "psi", "r"]
    runs = {kind: simulate_fmu(str(fmu_path), fmi_type=kind, start_values=start,
                               stop_time=2.0, output_interval=0.01, output=names,
                               **({"solver": "CVode", "relative_tolerance": 1e-10}
                                  if kind == "ModelExchange" else {}))
            for kind in ("CoSimulation", "ModelExchange")}
    for name in names:
        # CVode at rtol 1e-10 against RK4 at 1 ms: ~1e-10 relative seen (6e-7 of 4146 rpm);
        # 1e-8 relative, and 1e-8 absolute for psi and r, which start at 0.
        np.testing.assert_allclose(runs["ModelExchange"][name], runs["CoSimulation"][name],
                                   rtol=1e-8, atol=1e-8, err_msg=name)
