"""The FMU's numbers: hover, agreement with the independent reference model and with
scipy, the two formulations, RK4's order, a loop through theta = 90 deg, the paper's fits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmu_driver import Slave

from quadfmu.fmu import PAPER_SET
from quadfmu.model import paper, reference

PARAMS = reference.Parameters.from_toml(PAPER_SET)
POSE = ("X", "Y", "Z", "phi", "theta", "psi")
RATES_AND_VELOCITIES = ("Xdot", "Ydot", "Zdot", "p", "q", "r")
QUAT = ("qw", "qx", "qy", "qz")


def fmu_run(fmu_path, *, stop_time, step, rpm_rows=None, rpm=None, initial=None,
            names=POSE + RATES_AND_VELOCITIES + QUAT, **params):
    """Steps the FMU with rpm_rows[k] held on [k*step, (k+1)*step)."""
    s = Slave(fmu_path)
    start = dict(initial or {})
    if rpm is not None:
        start.update(zip(("n1", "n2", "n3", "n4"), rpm, strict=True))
    s.initialize(**params, **start)
    rows = s.run(stop_time, step, names,
                 rpm_of_step=None if rpm_rows is None else (lambda k: rpm_rows[k]))
    s.free()
    return {k: np.array(v) for k, v in rows.items()}


def angle_error(a, b):
    """Difference of two angles, modulo 2 pi."""
    return np.abs((np.asarray(a) - np.asarray(b) + math.pi) % (2 * math.pi) - math.pi)


def random_manoeuvre(seed, *, seconds=3.0, step=0.01, hold=0.25, spread=10.0):
    """rpm per communication interval: random levels around hover, held for `hold` s."""
    rng = np.random.default_rng(seed)
    n_levels = math.ceil(seconds / hold)
    levels = paper.HOVER_RPM + rng.uniform(-spread, spread, size=(n_levels, 4))
    per_level = round(hold / step)
    return np.repeat(levels, per_level, axis=0)[: round(seconds / step)]


def random_initial(seed):
    rng = np.random.default_rng(seed + 1000)
    return {
        "X": rng.uniform(-1, 1), "Y": rng.uniform(-1, 1), "Z": rng.uniform(0, 5),
        "phi": rng.uniform(-0.3, 0.3), "theta": rng.uniform(-0.3, 0.3),
        "psi": rng.uniform(-3, 3),
        "Xdot": rng.uniform(-1, 1), "Ydot": rng.uniform(-1, 1), "Zdot": rng.uniform(-1, 1),
        "p": rng.uniform(-0.2, 0.2), "q": rng.uniform(-0.2, 0.2), "r": rng.uniform(-0.5, 0.5),
    }


def test_hover_rpm_holds_pose_for_10_s(fmu_path):
    out = fmu_run(fmu_path, stop_time=10.0, step=0.01)
    for name in ("X", "Y", "Z"):
        assert np.max(np.abs(out[name])) < 1e-9, name
    for name in ("phi", "theta", "psi"):
        assert np.max(np.abs(out[name])) < 1e-9, name


@pytest.mark.parametrize("formulation", [1, 2])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_fmu_matches_scipy_integration_of_the_paper_equations(fmu_path, formulation, seed):
    rpm_rows = random_manoeuvre(seed)
    initial = random_initial(seed)
    fmu = fmu_run(fmu_path, stop_time=3.0, step=0.01, rpm_rows=rpm_rows, initial=initial,
                  formulation=formulation)
    ref = reference.simulate(rpm_rows, PARAMS, stop_time=3.0, step=0.01,
                             formulation={1: "body", 2: "hybrid"}[formulation],
                             method="solve_ivp", initial=initial)
    # The bar: 1e-6 m and rad over 3 s at the default internal step. RK4 at 1 ms
    # is ~1e-10 here, so this has room for rougher manoeuvres, not for a wrong sign.
    for name in ("X", "Y", "Z"):
        assert np.max(np.abs(fmu[name] - ref[name])) < 1e-6, name
    for name in ("phi", "theta", "psi"):
        assert np.max(angle_error(fmu[name], ref[name])) < 1e-6, name
    for name in RATES_AND_VELOCITIES:
        assert np.max(np.abs(fmu[name] - ref[name])) < 1e-6, name
    # The manoeuvre is not trivial: it moves and turns the vehicle.
    assert np.ptp(fmu["psi"]) > 0.05 and np.ptp(fmu["X"]) > 0.1


@pytest.mark.parametrize("formulation", [1, 2])
def test_fmu_matches_reference_rk4(fmu_path, formulation):
    rpm_rows = random_manoeuvre(7)
    initial = random_initial(7)
    fmu = fmu_run(fmu_path, stop_time=3.0, step=0.01, rpm_rows=rpm_rows, initial=initial,
                  formulation=formulation)
    ref = reference.simulate(rpm_rows, PARAMS, stop_time=3.0, step=0.01,
                             formulation={1: "body", 2: "hybrid"}[formulation],
                             method="rk4", internal_step=1e-3, initial=initial)
    # Same step, different attitude coordinates (quaternion vs Euler angles): both RK4
    # truncation errors are ~1e-11 at 1 ms, so they agree far below the 1e-6 bar.
    for name in POSE:
        assert np.max(angle_error(fmu[name], ref[name]) if name in ("phi", "theta", "psi")
                      else np.abs(fmu[name] - ref[name])) < 1e-8, name


def test_body_and_hybrid_formulations_agree(fmu_path):
    rpm_rows = random_manoeuvre(11)
    initial = random_initial(11)
    body = fmu_run(fmu_path, stop_time=3.0, step=0.01, rpm_rows=rpm_rows, initial=initial,
                   formulation=1)
    hybrid = fmu_run(fmu_path, stop_time=3.0, step=0.01, rpm_rows=rpm_rows, initial=initial,
                     formulation=2)
    # Eqs. (24) and (27) are the same physics in two frames; they differ by RK4's
    # truncation error (~1e-11 at 1 ms), not by modelling.
    for name in POSE + RATES_AND_VELOCITIES:
        assert np.max(np.abs(body[name] - hybrid[name])) < 1e-8, name


def test_rk4_observed_order_is_about_4(fmu_path):
    rpm_rows = random_manoeuvre(5, seconds=2.0, step=0.04, hold=0.4, spread=200.0)
    initial = {"p": 1.0, "q": -0.8, "r": 2.0, "Xdot": 2.0}
    ref = reference.simulate(rpm_rows, PARAMS, stop_time=2.0, step=0.04, method="solve_ivp",
                             initial=initial, rtol=1e-13, atol=1e-13)
    errors = []
    for h in (0.04, 0.02, 0.01):
        out = fmu_run(fmu_path, stop_time=2.0, step=0.04, rpm_rows=rpm_rows, initial=initial,
                      internal_step=h)
        errors.append(max(np.max(np.abs(out[n] - ref[n])) for n in ("X", "Y", "Z", "p", "q")))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    # Classical RK4 is fourth order; the observed order approaches 4 as h shrinks.
    assert all(3.5 < k < 4.5 for k in orders), (errors, orders)
    assert errors[-1] > 1e-11  # far above the reference's own error (rtol 1e-13)


def test_flight_through_theta_90_stays_finite_and_matches_reference(fmu_path):
    # Pitch up hard for 0.6 s, then coast at hover rpm: theta passes 90 deg and the
    # vehicle goes on turning over (a loop).
    step, seconds = 0.01, 2.0
    rows = np.tile([3400.0, 3760.0, 4100.0, 3760.0], (round(seconds / step), 1))
    rows[60:] = [3760.0, 3765.0, 3760.0, 3755.0]
    fmu = fmu_run(fmu_path, stop_time=seconds, step=step, rpm_rows=rows)
    ref = reference.simulate(rows, PARAMS, stop_time=seconds, step=step, formulation="rotation",
                             method="solve_ivp")
    for name, values in fmu.items():
        assert np.all(np.isfinite(values)), name
    assert np.max(fmu["theta"]) > math.radians(89.0)
    R_fmu = np.array([reference.rotation_from_quaternion(q) for q in
                      np.stack([fmu[n] for n in QUAT], axis=-1)])
    R_ref = np.array([reference.rotation_from_quaternion(q) for q in
                      np.stack([ref[n] for n in QUAT], axis=-1)])
    # The vehicle ends upside down (R33 < 0): it went over the top, not back.
    assert R_fmu[-1, 2, 2] < -0.5
    # Same 1e-6 bar as the random manoeuvres, on the rotation matrix (the Euler angles are
    # ill-conditioned at the pole) and on the position.
    assert np.max(np.abs(R_fmu - R_ref)) < 1e-6
    for name in ("X", "Y", "Z", "p", "q", "r"):
        assert np.max(np.abs(fmu[name] - ref[name])) < 1e-6, name


@pytest.mark.parametrize("figure", sorted(paper.FITS))
def test_default_parameters_meet_the_papers_fit(fmu_path, figure):
    fit = paper.FITS[figure]
    out = fmu_run(fmu_path, stop_time=5.0, step=0.01, rpm=paper.CASES[fit.case],
                  names=(fit.variable,))
    t = np.arange(len(out[fit.variable])) * 0.01
    mask = paper.in_window(fit, t)
    rel = paper.relative_difference(fit, t[mask], out[fit.variable][mask])
    # The project's calibration bar (issue 2): angles 5 % on 2..5 s, X and Y 10 % on 3..5 s.
    assert np.max(np.abs(rel)) <= fit.tolerance, (figure, np.max(np.abs(rel)))


def test_doStep_of_any_size_uses_equal_substeps(fmu_path):
    # One doStep of 0.25 s and 250 doSteps of 1 ms take the same 1 ms RK4 sub-steps, so
    # they agree to rounding; 0.0025 s steps use 3 sub-steps of 0.8333 ms each and
    # differ by RK4 truncation only.
    rpm = (3759.0, 3762.0, 3761.0, 3758.0)
    one = fmu_run(fmu_path, stop_time=0.25, step=0.25, rpm=rpm)
    many = fmu_run(fmu_path, stop_time=0.25, step=0.001, rpm=rpm)
    odd = fmu_run(fmu_path, stop_time=0.25, step=0.0025, rpm=rpm)
    for name in POSE:
        assert abs(one[name][-1] - many[name][-1]) < 1e-15, name
        assert abs(one[name][-1] - odd[name][-1]) < 1e-12, name
