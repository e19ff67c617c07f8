"""The same closed loop around quadfmu.reference as quadfmu.simulate closes around the FMU."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from quadfmu.errors import OptionError
from quadfmu.fmu.inputs import check_controller_output
from quadfmu.model import reference
from quadfmu.model.vehicle import vehicle


def closed_loop_reference(
    controller,
    *,
    stop_time: float,
    step: float = 0.01,
    params="paper",
    initial: Mapping[str, float] | None = None,
    force_E=None,
    internal_step: float = 1e-3,
) -> dict[str, np.ndarray]:
    """Closes the loop around quadfmu.reference (hybrid formulation, eq. 27) as
    quadfmu.simulate does around the FMU: `controller(t_k, outputs)` at every communication
    point, its rpm held over the step, RK4 in equal sub-steps no longer than internal_step.

    force_E, if given, is f(t) -> (Fx, Fy, Fz), an external force in N in the E-frame added
    to the translational dynamics (ξ̈ += F/m) and held over each step, as the FMU takes it
    through its inputs Fx_E, Fy_E, Fz_E. Returns the columns of
    quadfmu.reference.OUTPUT_NAMES plus n1..n4, rows as in quadfmu.simulate (the row at t_k
    holds the state at t_k and the rpm applied over the step that ended there; at t_0, those
    of the first step).
    """
    P = vehicle(params)
    n_steps = round(stop_time / step)
    if n_steps < 1 or abs(stop_time / step - n_steps) > 1e-9:
        raise OptionError(f"stop_time {stop_time} is not a whole number of steps {step}")
    n_sub = reference.number_of_substeps(step, internal_step)
    h = step / n_sub
    time = np.arange(n_steps + 1) * step
    states = np.empty((n_steps + 1, 12))
    states[0] = reference.initial_state("hybrid", initial)
    rpm = np.empty((n_steps, 4))
    for k in range(n_steps):
        outputs = _reference_outputs(states[k], rpm[k - 1] if k else None, P)
        t = float(time[k])
        rpm[k] = check_controller_output(controller(t, outputs), t)
        inputs = reference.inputs_from_rpm(rpm[k], P)
        push = np.zeros(12)
        if force_E is not None:
            push[6:9] = np.asarray(force_E(t), dtype=float) / P.m

        def f(x, inputs=inputs, push=push):
            return reference.hybrid_derivative(x, inputs, P) + push

        states[k + 1] = reference.rk4(f, states[k], h, n_sub)
    rows = np.vstack([rpm[:1], rpm])
    out = reference.outputs_from_states("hybrid", states, rows, P, time)
    out.update({f"n{i + 1}": rows[:, i] for i in range(4)})
    return out


def _reference_outputs(x: np.ndarray, last_rpm, P: reference.Parameters) -> dict[str, float]:
    """The FMU's outputs at hybrid state x (what quadfmu.simulate hands a controller), U1..U4
    from the rpm of the step that ended here (at t_0, hover's)."""
    xi, eta, xi_dot, omega_B = reference.unpack_state(x)
    R = reference.rotation_matrix(*eta)
    U = (reference.controls(reference.omega_from_rpm(last_rpm), P) if last_rpm is not None
         else (P.m * P.g, 0.0, 0.0, 0.0))
    phi, theta, psi = eta
    values = (*xi, reference.wrap_angle(phi), theta, reference.wrap_angle(psi), *(R.T @ xi_dot),
              *xi_dot, *omega_B, *U, *reference.quaternion_from_rotation(R))
    names = ("X", "Y", "Z", "phi", "theta", "psi", "u", "v", "w", "Xdot", "Ydot", "Zdot",
             "p", "q", "r", "U1", "U2", "U3", "U4", "qw", "qx", "qy", "qz")
    return {name: float(v) for name, v in zip(names, values, strict=True)}
