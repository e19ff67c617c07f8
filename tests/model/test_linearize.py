"""quadfmu.linearize and quadfmu.linearization.jacobians: the hand-derived A and B against
central differences of quadfmu.reference, the closed form at hover, and the linear model's
response against the nonlinear reference model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import quadfmu
from quadfmu.errors import OptionError, UnknownNameError
from quadfmu.model import reference
from quadfmu.model.linearization import jacobians
from quadfmu.model.vehicle import RPM_PER_RAD_S, mixer_matrix, vehicle

PAPER = vehicle("paper")
CASES = [(f, u) for f in ("hybrid", "body") for u in ("rpm", "U")]


def _derivative(formulation, inputs, x, u):
    """f(x, u) of quadfmu.reference, with u four rpm or U1..U4 (turned into rpm through
    the mixer, so that Ω follows U as the linearisation assumes)."""
    if inputs == "U":
        u = np.sqrt(np.linalg.solve(mixer_matrix(PAPER), u)) * RPM_PER_RAD_S
    return reference.DERIVATIVES[formulation](x, reference.inputs_from_rpm(u, PAPER), PAPER)


def _central_differences(formulation, inputs, x, u):
    """∂f/∂x and ∂f/∂u by central differences with a step of 1e-6 relative to each entry
    (at least 1e-6 absolute): truncation error ~h²·f''' ≈ 1e-12, rounding ε·|f|/h ≈ 1e-9."""
    def column(g, v, j):
        h = 1e-6 * max(1.0, abs(v[j]))
        e = np.zeros_like(v)
        e[j] = h
        return (g(v + e) - g(v - e)) / (2 * h)

    A = np.column_stack([column(lambda v: _derivative(formulation, inputs, v, u), x, j)
                         for j in range(12)])
    B = np.column_stack([column(lambda v: _derivative(formulation, inputs, x, v), u, j)
                         for j in range(4)])
    return A, B


def _assert_matches_differences(analytic, numeric):
    # The central differences carry about 1e-9 of rounding relative to the derivative's
    # size (their docstring); 1e-7 of the largest entry leaves room for that and is still
    # far below any real term of A or B (the smallest non-zero entry at hover, b·l/Ixx·2ω0
    # per rpm, is 1e-2 of the largest).
    scale = np.max(np.abs(numeric))
    np.testing.assert_allclose(analytic, numeric, rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("formulation, inputs", CASES)
@pytest.mark.parametrize("trim", [None, {"X": 1.0, "Y": -2.0, "Z": 3.0, "psi": 0.7}])
def test_hover_is_an_equilibrium(formulation, inputs, trim):
    lin = quadfmu.linearize("paper", trim=trim, formulation=formulation, inputs=inputs)
    # m·g = 4·b·ω0² holds to rounding: f0 is a few ulps of g (1e-15 m/s²), not 1e-12.
    assert np.max(np.abs(lin.f0)) < 1e-12
    f = _derivative(formulation, inputs, lin.x0, lin.u0)
    assert np.max(np.abs(f)) < 1e-12  # the same, from the reference model itself


@pytest.mark.parametrize("formulation, inputs", CASES)
@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5])
def test_hover_jacobians_match_central_differences(formulation, inputs, psi):
    lin = quadfmu.linearize("paper", trim={"X": 0.5, "Z": 2.0, "psi": psi},
                            formulation=formulation, inputs=inputs)
    A, B = _central_differences(formulation, inputs, lin.x0, lin.u0)
    _assert_matches_differences(lin.A, A)
    _assert_matches_differences(lin.B, B)


@pytest.mark.parametrize("formulation, inputs", CASES)
@pytest.mark.parametrize("seed", range(4))
def test_jacobians_match_central_differences_away_from_hover(formulation, inputs, seed):
    # Tilted, moving, spinning and with unequal rotors, so that every term of the
    # derivation (T's derivatives, Coriolis, gyroscopic, the Ω chain in U) is non-zero.
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, 12)  # |θ| < 1 rad keeps well away from θ = ±90°
    rpm = 3760.0 + rng.uniform(-500.0, 500.0, 4)
    u = rpm if inputs == "rpm" else np.array(reference.inputs_from_rpm(rpm, PAPER)[:4])
    lin = jacobians(x, u, PAPER, formulation=formulation, inputs=inputs)
    A, B = _central_differences(formulation, inputs, x, u)
    _assert_matches_differences(lin.A, A)
    _assert_matches_differences(lin.B, B)
    # f0 is the reference model's derivative itself (same operations, so to rounding).
    np.testing.assert_allclose(lin.f0, _derivative(formulation, inputs, x, u),
                               rtol=1e-12, atol=1e-12)


def test_hover_matrices_have_the_closed_form_of_the_docstring():
    psi = 0.7
    lin = quadfmu.linearize("paper", trim={"psi": psi})
    P, g = PAPER, PAPER.g
    i = lin.index
    A = np.zeros((12, 12))
    for a, b in (("X", "Xdot"), ("Y", "Ydot"), ("Z", "Zdot"),
                 ("phi", "p"), ("theta", "q"), ("psi", "r")):
        A[i(a), i(b)] = 1.0
    A[i("Xdot"), i("phi")], A[i("Xdot"), i("theta")] = g * math.sin(psi), g * math.cos(psi)
    A[i("Ydot"), i("phi")], A[i("Ydot"), i("theta")] = -g * math.cos(psi), g * math.sin(psi)
    omega0 = math.sqrt(P.m * g / (4 * P.b))
    dU_dn = 2 * omega0 / RPM_PER_RAD_S * mixer_matrix(P)
    B = np.zeros((12, 4))
    B[[i("Zdot"), i("p"), i("q"), i("r")]] = dU_dn / np.array([[P.m], [P.Ixx], [P.Iyy], [P.Izz]])
    # The same numbers by different operations: equal to a few ulps (1e-15 relative).
    np.testing.assert_allclose(lin.A, A, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(lin.B, B, rtol=1e-13, atol=1e-18)
    assert lin.states == reference.STATE_NAMES["hybrid"]
    assert lin.inputs == ("n1", "n2", "n3", "n4")
    # The paper's hover speed (Table 1, case 1).
    np.testing.assert_allclose(lin.u0, 3760.0, rtol=1e-12)


def test_hover_in_u_has_the_inverse_inertias_as_b():
    lin = quadfmu.linearize("paper", inputs="U", formulation="body")
    i = lin.index
    assert lin.inputs == ("U1", "U2", "U3", "U4")
    np.testing.assert_allclose(lin.u0, [PAPER.m * PAPER.g, 0, 0, 0], atol=1e-12)
    expected = np.zeros((12, 4))
    expected[[i("w"), i("p"), i("q"), i("r")], [0, 1, 2, 3]] = [
        1 / PAPER.m, 1 / PAPER.Ixx, 1 / PAPER.Iyy, 1 / PAPER.Izz]
    # Ω's chain term is multiplied by p or q, both zero at hover: B is exact to rounding.
    np.testing.assert_allclose(lin.B, expected, rtol=1e-13, atol=1e-13)


def _linear_response(lin, du, t):
    """x(t) − x0 of ẋ = A·x + B·du from rest, by the exponential of [[A, B], [0, 0]]."""
    M = np.zeros((16, 16))
    M[:12, :12], M[:12, 12:] = lin.A, lin.B
    return np.array([scipy.linalg.expm(M * tk)[:12, 12:] @ du for tk in t])


@pytest.mark.parametrize("direction", [(1, 0, 0, 0), (0, -1, 0, 1), (-1, 1, -1, 1), (1, 1, 1, 1)])
def test_linear_step_response_matches_the_nonlinear_reference(direction):
    lin = quadfmu.linearize("paper")
    every = 10  # compare at t = 0.1, 0.2, ... 1 s
    t = np.arange(0, 101, every) * 0.01

    def residual(size):
        du = size * np.asarray(direction, dtype=float)
        # RK4 at the 10 ms step: the response is close to a polynomial in t, which RK4
        # integrates almost exactly (it differs from 1 ms sub-steps by 1e-12, far below
        # the residual of 1e-7 and more).
        run = reference.simulate(lin.u0 + du, PAPER, stop_time=1.0, step=0.01,
                                 formulation="hybrid", internal_step=0.01)
        nonlinear = np.column_stack([run[name][::every] for name in lin.states]) - lin.x0
        linear = _linear_response(lin, du, t)
        return np.max(np.abs(nonlinear - linear)), np.max(np.abs(linear))

    error, response = residual(1.0)  # 1 rpm for 1 s (Table 1's size): up to 1.2° of roll
    # Small input, small mismatch: the neglected terms (sin φ vs φ, cos φ vs 1, ω² vs its
    # tangent) are of second order, here at most 0.7 % of the response.
    assert error < 0.01 * response
    # And they are second order: halving the input quarters them (a wrong first-order
    # term of A or B would only halve them).
    half, _ = residual(0.5)
    assert 0.2 < half / error < 0.3


def test_linearize_takes_a_parameter_set_a_mapping_or_parameters():
    os4 = quadfmu.load_parameter_set("os4")
    a = quadfmu.linearize(os4)
    b = quadfmu.linearize("os4")
    c = quadfmu.linearize(os4.values())
    for other in (b, c):
        np.testing.assert_array_equal(a.A, other.A)
        np.testing.assert_array_equal(a.B, other.B)
    np.testing.assert_allclose(a.u0, os4.hover_rpm, rtol=1e-12)  # the set's own hover


def test_linearize_rejects_what_it_cannot_do():
    with pytest.raises(OptionError, match="formulation"):
        quadfmu.linearize(formulation="rotation")
    with pytest.raises(OptionError, match="inputs"):
        quadfmu.linearize(inputs="omega")
    with pytest.raises(UnknownNameError, match="phi"):
        quadfmu.linearize(trim={"phi": 0.1})  # a tilted vehicle does not hover
    with pytest.raises(OptionError, match="finite"):
        quadfmu.linearize(trim={"Z": math.nan})
    with pytest.raises(OptionError, match="rpm instead"):
        jacobians(np.zeros(12), [0.0, 0.0, 0.0, 0.0], PAPER, inputs="U")  # rotors stopped
