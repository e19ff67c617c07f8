"""Linearisation of the paper's model: A and B at a trim point, derived by hand.

    import quadfmu
    lin = quadfmu.linearize("paper")                 # hover, hybrid state, rpm inputs
    lin.A, lin.B, lin.states, lin.inputs, lin.x0, lin.u0

`linearize` returns the Jacobians of ẋ = f(x, u) at hover (or at hover with a given
position and yaw); `jacobians` returns them at any state and input, equilibrium or not. Both
are written out from the paper's equations below and checked in tests/model/test_linearize.py
against central differences of quadfmu.reference's derivative functions. Symbols, frames and
state layouts are quadfmu.reference's (docs/conventions.md).

Derivation
----------
Write S(a) for the skew matrix with S(a)·x = a × x, e1, e2, e3 for the unit vectors, c and s
for cos and sin, and t for tan. The inputs reach the dynamics through the controls and the
gyroscopic residual (eqs. 14, 16, 18-20)::

    U = M·ω²,   M = [[b, b, b, b], [0, -bl, 0, bl], [-bl, 0, bl, 0], [-d, d, -d, d]]
    Ω = σ·ω,    σ = (-1, 1, -1, 1)

Attitude (eqs. 7, 8). R = Rz(ψ)·Ry(θ)·Rx(φ). Each elementary rotation obeys
Rk(α)' = S(ek)·Rk(α) = Rk(α)·S(ek), so each angle turns R about an axis fixed in E::

    ∂R/∂ψ = S(kψ)·R,  ∂R/∂θ = S(kθ)·R,  ∂R/∂φ = S(kφ)·R
    kψ = e3,  kθ = Rz·e2 = (-sψ, cψ, 0),  kφ = R·e1

and for any vector a fixed in B, ∂(R·a)/∂η_j = k_j × (R·a). T of eq. (8) depends on φ and
θ only; with ω^B = (p, q, r)::

    ∂(T·ω)/∂φ = (cφ·tθ·q − sφ·tθ·r,  −sφ·q − cφ·r,  (cφ·q − sφ·r)/cθ)
    ∂(T·ω)/∂θ = (sφ·q + cφ·r)/cθ² · (1, 0, sθ)
    ∂(T·ω)/∂ω = T

Angular dynamics (eqs. 10, 14, 24; the same in both formulations), with the rotors'
angular momentum h = κ·Jtp·Ω along Z_B, κ = −1 for gyro_form 1 (the rotor spins of eq. 20)
and κ = +1 for gyro_form 2 (eq. 14 as printed)::

    ṗ = ((Iyy − Izz)·q·r − κ·Jtp·q·Ω + U2)/Ixx
    q̇ = ((Izz − Ixx)·p·r + κ·Jtp·p·Ω + U3)/Iyy
    ṙ = ((Ixx − Iyy)·p·q + U4)/Izz

    ∂ω̇/∂ω = [[0, ((Iyy − Izz)·r − κ·Jtp·Ω)/Ixx, (Iyy − Izz)·q/Ixx],
              [((Izz − Ixx)·r + κ·Jtp·Ω)/Iyy, 0, (Izz − Ixx)·p/Iyy],
              [(Ixx − Iyy)·q/Izz, (Ixx − Iyy)·p/Izz, 0]]
    ∂ω̇/∂(U2, U3, U4) = diag(1/Ixx, 1/Iyy, 1/Izz),   ∂ω̇/∂Ω = κ·(−Jtp·q/Ixx, Jtp·p/Iyy, 0)

Hybrid formulation, x = (ξ, η, ξ̇, ω^B) (eq. 27): ξ̈ = R·e3·U1/m − g·e3, so with a = R·e3::

    ∂ξ̈/∂η_j = (U1/m)·k_j × a,   ∂ξ̈/∂U1 = a/m

Body formulation, x = (ξ, η, v^B, ω^B) (eq. 24): ξ̇ = R·v^B and
v̇^B = −ω^B × v^B + g·(sθ, −cθ·sφ, −cθ·cφ) + e3·U1/m, so::

    ∂ξ̇/∂η_j = k_j × (R·v^B),   ∂ξ̇/∂v^B = R
    ∂v̇/∂φ = g·(0, −cθ·cφ, cθ·sφ),   ∂v̇/∂θ = g·(cθ, sθ·sφ, sθ·cφ)
    ∂v̇/∂v^B = −S(ω^B),   ∂v̇/∂ω^B = S(v^B),   ∂v̇/∂U1 = e3/m

Nothing depends on ξ, nor on ψ except through R. Inputs, by the chain rule:

- "rpm", u = (n1..n4): ω_i = n_i·π/30, so ∂U/∂n_i = M[:, i]·2·ω_i·π/30 and
  ∂Ω/∂n_i = σ_i·π/30.
- "U", u = (U1..U4): the rotor speeds follow from U (ω² = M⁻¹·U, the mixer that
  quadfmu.control inverts), so Ω does too: ∂Ω/∂U = Σ_i σ_i/(2·ω_i)·M⁻¹[i, :]. Every ω_i
  must be positive there.

Hover. With φ = θ = 0, ω^B = 0, v = 0, all ω_i = ω0 where m·g = 4·b·ω0² (so U1 = m·g,
U2 = U3 = U4 = 0, Ω = 0) and any ψ0 and ξ0, f = 0: hover is an equilibrium. T = I there and
every term with p, q, r, v or Ω vanishes, leaving (hybrid; cψ = cos ψ0, sψ = sin ψ0)::

    Ẋ = Xdot, Ẏ = Ydot, Ż = Zdot,   φ̇ = p, θ̇ = q, ψ̇ = r
    Ẍ = g·(sψ·φ + cψ·θ),   Ÿ = g·(sψ·θ − cψ·φ),   Z̈ = δU1/m
    ṗ = δU2/Ixx,   q̇ = δU3/Iyy,   ṙ = δU4/Izz

(body: ξ̇ = Rz(ψ0)·v^B, u̇ = g·θ, v̇ = −g·φ, ẇ = δU1/m). The gyroscopic torque drops out
entirely: it is a product of Ω and a body rate, both zero at hover. In rpm,
δU = 2·ω0·(π/30)·M·δn.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from quadfmu.checks import finite_number
from quadfmu.errors import OptionError, UnknownNameError
from quadfmu.model import reference
from quadfmu.model.vehicle import FORMULATIONS as FORMULATIONS
from quadfmu.model.vehicle import RPM_PER_RAD_S as RPM_PER_RAD_S
from quadfmu.model.vehicle import hover_omega as hover_omega
from quadfmu.model.vehicle import mixer_matrix as mixer_matrix
from quadfmu.model.vehicle import vehicle as vehicle

INPUT_KINDS = ("rpm", "U")

INPUT_NAMES = {"rpm": ("n1", "n2", "n3", "n4"), "U": ("U1", "U2", "U3", "U4")}
INPUT_UNITS = {"rpm": ("rpm",) * 4, "U": ("N", "N.m", "N.m", "N.m")}

# What a hover trim may set: the position and the yaw angle (anything else would not be
# an equilibrium).
TRIM_NAMES = ("X", "Y", "Z", "psi")

# Rotor spin signs of Ω = σ·ω, eq. (14).
SIGMA = np.array([-1.0, 1.0, -1.0, 1.0])

# κ of h = κ·Jtp·Ω for each gyro_form (module docstring).
GYRO_SIGN = {1: -1.0, 2: 1.0}

@dataclass(frozen=True)
class LinearModel:
    """ẋ ≈ A·(x − x0) + B·(u − u0) + f0 near the operating point (x0, u0).

    states and inputs name the entries of x and u (quadfmu.reference.STATE_NAMES for the
    formulation; n1..n4 in rpm or U1..U4 in N and N.m). f0 = f(x0, u0) is zero at a trim.
    """

    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    x0: np.ndarray
    u0: np.ndarray
    f0: np.ndarray
    formulation: str
    parameters: reference.Parameters

    def index(self, name: str) -> int:
        """Position of a state or input name in x or u."""
        for names in (self.states, self.inputs):
            if name in names:
                return names.index(name)
        raise UnknownNameError("state or input", name, (*self.states, *self.inputs))


def hover_state(formulation: str = "hybrid", trim: Mapping[str, float] | None = None):
    """The packed hover state: at rest at (X, Y, Z) with yaw psi (rad), level."""
    _check_choice("formulation", formulation, FORMULATIONS)
    trim = dict(trim or {})
    for name in trim:
        if name not in TRIM_NAMES:
            raise UnknownNameError("trim value", name, TRIM_NAMES)
    values = {}
    for name, value in trim.items():
        values[name] = finite_number(f"trim {name}", value)
    return reference.initial_state(formulation, values)


def linearize(
    params="paper",
    *,
    trim: Mapping[str, float] | None = None,
    formulation: str = "hybrid",
    inputs: str = "rpm",
) -> LinearModel:
    """A and B of the paper's model at hover (the module docstring derives them).

    params       a parameter-set name ("paper"), TOML path, ParameterSet, mapping or
                 quadfmu.reference.Parameters
    trim         where to hover: any of X, Y, Z (m) and psi (rad); unnamed ones are 0.
                 The vehicle is level and at rest, every rotor at the hover speed.
    formulation  "hybrid" (eq. 27, velocity in E) or "body" (eq. 24, velocity in B)
    inputs       "rpm" (u = n1..n4) or "U" (u = U1..U4)
    """
    P = vehicle(params)
    _check_choice("inputs", inputs, INPUT_KINDS)
    x0 = hover_state(formulation, trim)
    n0 = hover_omega(P) * RPM_PER_RAD_S
    rpm0 = np.full(4, n0)
    u0 = rpm0 if inputs == "rpm" else np.array(reference.inputs_from_rpm(rpm0, P)[:4])
    return jacobians(x0, u0, P, formulation=formulation, inputs=inputs)


def jacobians(x, u, params="paper", *, formulation: str = "hybrid", inputs: str = "rpm"
              ) -> LinearModel:
    """A = ∂f/∂x and B = ∂f/∂u at any state x (packed, 12 entries) and input u (four rpm or
    U1..U4), equilibrium or not; f0 = f(x, u)."""
    P = vehicle(params)
    _check_choice("formulation", formulation, FORMULATIONS)
    _check_choice("inputs", inputs, INPUT_KINDS)
    x = np.array(x, dtype=float)
    u = np.array(u, dtype=float)
    if x.shape != (12,) or u.shape != (4,):
        raise OptionError(f"x must have 12 entries and u 4, got {x.shape} and {u.shape}")

    M = mixer_matrix(P)
    if inputs == "rpm":
        omega = reference.omega_from_rpm(u)
        dw2_du = np.diag(2.0 * omega / RPM_PER_RAD_S)  # ∂ω²/∂n
        dU_du = M @ dw2_du
        dOmega_du = SIGMA / RPM_PER_RAD_S
    else:
        omega_sq = np.linalg.solve(M, u)
        if np.any(omega_sq <= 0.0):
            raise OptionError(
                f"U = {tuple(u)} needs a rotor speed of zero or less (ω² = {tuple(omega_sq)}); "
                "Ω is not differentiable in U there: linearise in rpm instead"
            )
        omega = np.sqrt(omega_sq)
        dU_du = np.eye(4)
        dOmega_du = (SIGMA / (2.0 * omega)) @ np.linalg.inv(M)
    U1, U2, U3, U4 = (float(v) for v in M @ omega**2)
    Omega = float(SIGMA @ omega)

    xi, (phi, theta, psi), vel, omega_B = reference.unpack_state(x)
    p, q, r = omega_B
    R = reference.rotation_matrix(phi, theta, psi)
    T = reference.euler_rate_matrix(phi, theta)
    axes = _rotation_axes(R, psi)  # columns k_φ, k_θ, k_ψ

    A = np.zeros((12, 12))
    Bc = np.zeros((12, 5))  # columns ∂f/∂(U1, U2, U3, U4, Ω)
    pos, att, lin, ang = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)

    # Euler rates, eq. (8)
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    tt = st / ct
    A[att, 3] = [cf * tt * q - sf * tt * r, -sf * q - cf * r, (cf * q - sf * r) / ct]
    A[att, 4] = (sf * q + cf * r) / ct**2 * np.array([1.0, 0.0, st])
    A[att, ang] = T

    # Angular dynamics, eqs. (10), (14), (24)
    Ixx, Iyy, Izz = P.Ixx, P.Iyy, P.Izz
    Jtp = GYRO_SIGN[P.gyro_form] * P.Jtp  # κ·Jtp: h = κ·Jtp·Ω (module docstring)
    A[ang, ang] = [
        [0.0, ((Iyy - Izz) * r - Jtp * Omega) / Ixx, (Iyy - Izz) * q / Ixx],
        [((Izz - Ixx) * r + Jtp * Omega) / Iyy, 0.0, (Izz - Ixx) * p / Iyy],
        [(Ixx - Iyy) * q / Izz, (Ixx - Iyy) * p / Izz, 0.0],
    ]
    Bc[ang, 1:4] = np.diag([1.0 / Ixx, 1.0 / Iyy, 1.0 / Izz])
    Bc[ang, 4] = [-Jtp * q / Ixx, Jtp * p / Iyy, 0.0]

    if formulation == "hybrid":
        a = R[:, 2]
        A[pos, lin] = np.eye(3)
        A[lin, att] = (U1 / P.m) * np.cross(axes.T, a).T
        Bc[lin, 0] = a / P.m
    else:
        v = vel
        A[pos, att] = np.cross(axes.T, R @ v).T
        A[pos, lin] = R
        A[lin, 3] = P.g * np.array([0.0, -ct * cf, ct * sf])
        A[lin, 4] = P.g * np.array([ct, st * sf, st * cf])
        A[lin, lin] = -reference.skew(omega_B)
        A[lin, ang] = reference.skew(v)
        Bc[lin, 0] = np.array([0.0, 0.0, 1.0]) / P.m

    B = Bc[:, :4] @ dU_du + np.outer(Bc[:, 4], dOmega_du)
    f0 = reference.DERIVATIVES[formulation](
        x, reference.Inputs(U1, U2, U3, U4, Omega, Jtp * Omega), P
    )
    return LinearModel(
        A=A,
        B=B,
        states=reference.STATE_NAMES[formulation],
        inputs=INPUT_NAMES[inputs],
        x0=x,
        u0=u,
        f0=f0,
        formulation=formulation,
        parameters=P,
    )


def _rotation_axes(R: np.ndarray, psi: float) -> np.ndarray:
    """Columns k_φ = R·e1, k_θ = Rz(ψ)·e2, k_ψ = e3: ∂R/∂η_j = S(k_j)·R (module docstring)."""
    return np.column_stack([R[:, 0], [-math.sin(psi), math.cos(psi), 0.0], [0.0, 0.0, 1.0]])


def _check_choice(what: str, value, choices) -> None:
    if value not in choices:
        raise OptionError(f"{what} must be one of {', '.join(map(repr, choices))}, not {value!r}")
