"""Model Exchange: an importer's integrator (fmpy's CVode) on the FMU's derivatives gives the
co-simulation results; the quaternion's norm is free and does not leak into the physics."""

from __future__ import annotations

import ctypes
import math
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmu_driver import Slave
from fmu_me_driver import NX, Model

from quadfmu.fmu import PAPER_SET
from quadfmu.model import paper, reference

POSE = ("X", "Y", "Z", "phi", "theta", "psi")
RATES_AND_VELOCITIES = ("Xdot", "Ydot", "Zdot", "p", "q", "r", "u", "v", "w")
QUAT = ("qw", "qx", "qy", "qz")
STATES = ("state.X", "state.Y", "state.Z", "state.V1", "state.V2", "state.V3", "state.p",
          "state.q", "state.r", "state.qw", "state.qx", "state.qy", "state.qz")
INITIAL = {"Z": 2.0, "phi": 0.2, "theta": -0.1, "psi": 1.0, "Xdot": 0.5, "Ydot": -0.3,
           "Zdot": 0.2, "p": 0.3, "q": -0.2, "r": 0.4}


def angle_error(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi)


def test_fmu_declares_model_exchange_with_13_states_and_no_events(fmu_path):
    with zipfile.ZipFile(fmu_path) as zf:
        root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    me = root.find("ModelExchange")
    assert me is not None and me.get("modelIdentifier") == "Quadcopter"
    assert root.get("numberOfEventIndicators") == "0"
    assert [f.get("name") for f in me.find("SourceFiles")] == [
        "quad_model.c", "quad_fmu.c", "fmu_glue.c", "fmi2_glue.c"]
    # Co-simulation keeps its capabilities next to it.
    assert root.find("CoSimulation").get("canHandleVariableCommunicationStepSize") == "true"
    variables = root.find("ModelVariables").findall("ScalarVariable")
    names = [v.get("name") for v in variables]
    derivatives = [int(u.get("index")) for u in root.find("ModelStructure/Derivatives")]
    assert len(derivatives) >= NX
    # Each derivative names its state; the core's 13 come first, in its state-vector order.
    states = [names[int(variables[i - 1].find("Real").get("derivative")) - 1]
              for i in derivatives]
    assert tuple(states[:NX]) == STATES
    assert [names[i - 1] for i in derivatives] == [f"der({s})" for s in states]
    for i in derivatives:
        assert variables[i - 1].get("causality") == "local"


@pytest.mark.parametrize("formulation", [1, 2])
@pytest.mark.parametrize("case", [3, 4])
def test_cvode_on_model_exchange_matches_co_simulation(fmu_path, formulation, case):
    start = {**dict(zip(("n1", "n2", "n3", "n4"), paper.CASES[case], strict=True)), **INITIAL,
             "formulation": formulation}
    names = list(POSE + RATES_AND_VELOCITIES + QUAT)
    cs = simulate_fmu(str(fmu_path), fmi_type="CoSimulation", stop_time=5.0,
                      output_interval=0.01, start_values=start, output=names)
    me = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", stop_time=5.0,
                      output_interval=0.01, start_values=start, output=names,
                      relative_tolerance=1e-10)
    np.testing.assert_allclose(me["time"], cs["time"], rtol=0, atol=1e-12)
    # The bar. Co-simulation's RK4 at 1 ms is ~1e-10 off the exact solution and
    # CVode at rtol 1e-10 ~1e-8 over 5 s (X reaches ~10 m), so 1e-6 holds with room;
    # a wrong sign or a frame mix-up would be off by metres.
    for name in names:
        err = angle_error(me[name], cs[name]) if name in ("phi", "psi") else \
            np.abs(me[name] - cs[name])
        assert np.max(err) < 1e-6, (name, np.max(err))
    assert np.ptp(cs["theta"]) > 0.2 or np.ptp(cs["phi"]) > 0.2  # the manoeuvre happened


@pytest.mark.parametrize("formulation", [1, 2])
def test_cvode_on_model_exchange_matches_the_reference_model(fmu_path, formulation):
    # Co-simulation shares the derivative with Model Exchange, so a physics error would pass
    # the test above: compare with the independent numpy model as well. Case 4 with the
    # rates of INITIAL: every rotor speed different (Omega != 0) and p, q != 0, so the
    # gyroscopic, Euler and thrust terms all act.
    start = {**dict(zip(("n1", "n2", "n3", "n4"), paper.CASES[4], strict=True)), **INITIAL,
             "formulation": formulation}
    names = list(POSE + RATES_AND_VELOCITIES)
    me = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", stop_time=2.0,
                      output_interval=0.01, start_values=start, output=names,
                      relative_tolerance=1e-10)
    ref = reference.simulate(paper.CASES[4], reference.Parameters.from_toml(PAPER_SET),
                             stop_time=2.0, step=0.01, method="rk4", internal_step=1e-3,
                             formulation={1: "body", 2: "hybrid"}[formulation],
                             initial=INITIAL)
    # As against co-simulation: CVode at rtol 1e-10 is ~1e-8 off over 2 s (seen: 1.4e-8),
    # the reference's RK4 at 1 ms far less; the gyroscopic term alone moves p and q by
    # 2e-4 and 8e-4 here, gravity's sign by metres.
    for name in names:
        err = angle_error(me[name], ref[name]) if name in ("phi", "psi") else \
            np.abs(me[name] - ref[name])
        assert np.max(err) < 1e-6, (name, np.max(err))


def test_co_simulation_reports_the_states_and_their_derivatives(fmu_path):
    s = Slave(fmu_path).initialize(n1=3759.0, n3=3761.0, **INITIAL)
    for k in range(50):
        s.step(0.01, k * 0.01)
    values = dict(zip(STATES, s.getn(list(STATES)), strict=True))
    der = dict(zip(STATES, s.getn([f"der({n})" for n in STATES]), strict=True))
    out = dict(zip(POSE + RATES_AND_VELOCITIES + QUAT,
                   s.getn(list(POSE + RATES_AND_VELOCITIES + QUAT)), strict=True))
    s.free()
    # The states are the outputs' source: equal, bit for bit where no arithmetic is between.
    for name in ("X", "Y", "Z", "p", "q", "r"):
        assert values[f"state.{name}"] == out[name]
    # Body frame: V = v_B.
    assert (values["state.V1"], values["state.V2"], values["state.V3"]) == \
        (out["u"], out["v"], out["w"])
    # der(X) = Xdot in either frame; R v_B and the output Xdot are the same products.
    for pos, vel in (("X", "Xdot"), ("Y", "Ydot"), ("Z", "Zdot")):
        assert abs(der[f"state.{pos}"] - out[vel]) < 1e-15
    # The quaternion as integrated is a unit one in co-simulation (RK4 renormalises).
    q = np.array([values[f"state.q{c}"] for c in "wxyz"])
    assert abs(np.linalg.norm(q) - 1) < 1e-15


def test_states_and_derivatives_through_model_exchange_functions_match_get_real(fmu_path):
    m = Model(fmu_path).initialize(n2=3765.0, **INITIAL)
    x = m.states()
    assert x[:NX] == m.getn(list(STATES))
    dx = m.derivatives()
    assert dx[:NX] == m.getn([f"der({n})" for n in STATES])
    m.free()


def test_state_nominals_are_the_tables_and_the_rotor_speeds_are_of_order_hover(fmu_path):
    m = Model(fmu_path).initialize(**INITIAL)
    nominals = (ctypes.c_double * m.nx)()
    m.fmu.getNominalsOfContinuousStates(nominals, m.nx)
    # The state of each derivative, in the order of ModelStructure/Derivatives, with the
    # nominal the model description declares (1 when it declares none, as FMI 2.0 says).
    by_vr = {v.valueReference: v for v in m.md.modelVariables if v.type == "Real"}
    states = [by_vr[d.variable.derivative.valueReference] for d in m.md.derivatives]
    declared = [float(v.nominal) if v.nominal is not None else 1.0 for v in states]
    assert list(nominals) == declared
    rotors = [nominal for v, nominal in zip(states, nominals, strict=True)
              if v.name.startswith("state.n")]
    assert rotors == [3760.0] * 4
    m.free()


def test_quaternion_norm_does_not_reach_outputs_or_physics(fmu_path):
    m = Model(fmu_path).initialize(n1=3770.0, n4=3750.0, **INITIAL)
    x = m.states()
    names = list(POSE + RATES_AND_VELOCITIES + QUAT)
    unit_out = m.getn(names)
    unit_dx = m.derivatives()
    # The same attitude with |q| = 2 and the opposite sign.
    scaled = x[:9] + [-2.0 * c for c in x[9:NX]] + x[NX:]
    m.set_states(scaled)
    for name, a, b in zip(names, unit_out, m.getn(names), strict=True):
        # q/|q| of -2q is -q: the same rotation; dividing by 2 is exact, so only the
        # products inside R differ in rounding (a few ulps).
        assert abs(a - b) < 1e-14, name
    dx = m.derivatives()
    for i in range(9):
        assert abs(dx[i] - unit_dx[i]) < 1e-14, STATES[i]
    # The quaternion rows: tangent part scaled with q, plus the pull back to |q| = 1:
    # d|q|^2/dt = 2 q.q_dot = 2 (1 - |q|^2) |q|^2 / s = -24 for |q| = 2.
    q, qdot = np.array(scaled[9:NX]), np.array(dx[9:NX])
    assert abs(2 * q @ qdot - 2 * (1 - 4) * 4) < 1e-12
    m.free()


def test_model_exchange_refuses_states_it_cannot_read_an_attitude_from(fmu_path):
    m = Model(fmu_path).initialize()
    x = m.states()
    saved = m.fmu.getFMUstate()
    for bad, words in (([math.nan] + x[1:], "state.X = nan"),
                       (x[:9] + [0.0, 0.0, 0.0, 0.0] + x[NX:], "|q| = 0"),
                       (x[:4] + [math.inf] + x[5:], "state.V2 = inf")):
        status = m.raw("fmi2SetContinuousStates", m.c, (ctypes.c_double * m.nx)(*bad), m.nx)
        assert status == 3  # fmi2Error
        assert words in m.errors()[-1], m.errors()[-1]
        # The refused call changed nothing, and a saved state leaves the error state.
        m.fmu.setFMUstate(saved)
        assert m.states() == x
    m.free()


def test_long_model_exchange_run_keeps_the_quaternion_norm_near_one(fmu_path):
    # Two minutes of a turning, pitching flight at a loose tolerance: CVode's error lets
    # |q| wander, the restoring term keeps it within the tolerance's order of 1.
    start = {"n1": 3759.0, "n3": 3761.0, "n2": 3761.0, "n4": 3759.0, "r": 2.0, "p": 1.0}
    me = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", stop_time=120.0,
                      output_interval=0.1, start_values=start, relative_tolerance=1e-4,
                      output=["state.qw", "state.qx", "state.qy", "state.qz", "qw"])
    norm = np.sqrt(sum(me[f"state.q{c}"] ** 2 for c in "wxyz"))
    assert np.all(np.isfinite(norm))
    # Seen: 1.5e-5. CVode's local errors (rtol 1e-4) move |q| a little each step and the
    # restoring term takes it back at 1/s, so the norm stays at the tolerance's order.
    assert np.max(np.abs(norm - 1)) < 1e-3
    assert np.all(me["qw"] >= 0)  # the output is sign-fixed, whatever was integrated
