"""The controllers' defaults as QuadController.fmu's parameters, so that the FMU and
quadfmu.control fly the same controller by default."""

from __future__ import annotations

from quadfmu.control.lqr import CruiseSpeeds, LQRWeights
from quadfmu.control.pid import PIDGains
from quadfmu.model.vehicle import STATE_NAMES


def fmu_parameter_defaults() -> dict[str, float]:
    """The default gains, weights and rotor limit of these controllers under the names of
    QuadController.fmu's parameters (the "control" start values of
    fmu_src/QuadController/controller.toml), so that the FMU and this module fly the same
    controller by default."""
    w, G = LQRWeights(), PIDGains()
    deviations = (*w.position, *w.attitude, *w.velocity, *w.rates)
    values = {f"lqr_dev_{name}": dev for name, dev in zip(STATE_NAMES, deviations, strict=True)}
    values.update({f"lqr_dev_U{k}": a for k, a in enumerate(w.accelerations, start=1)})
    for loop, gains in (("xy", G.horizontal), ("z", G.vertical)):
        for name in ("kp", "kd", "ki", "integral_limit", "integral_zone"):
            values[f"pid_{loop}_{name}"] = getattr(gains, name)
    for loop, gains in (("att", G.attitude), ("yaw", G.yaw)):
        values[f"pid_{loop}_kp"], values[f"pid_{loop}_kd"] = gains.kp, gains.kd
    values["max_tilt"] = G.max_tilt
    values["lqr_cruise_xy"], values["lqr_cruise_z"] = CruiseSpeeds().horizontal, \
        CruiseSpeeds().vertical
    # DEFAULT_MAX_RPM_OVER_HOVER = √2: thrust grows with ω², so the FMU's sqrt(2.0) gives it.
    values["thrust_to_weight"] = 2.0
    return {name: float(v) for name, v in values.items()}
