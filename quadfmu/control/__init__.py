"""Closed-loop controllers for the FMU: a cascaded PID and an LQR, each a callable
``ctrl(t, outputs) -> (n1, n2, n3, n4)`` that quadfmu.simulate calls every communication step
(or every `controller_period`).

    import quadfmu
    from quadfmu.control import LQR, Setpoint
    ctrl = LQR("paper", setpoint=Setpoint(Z=1.0))
    result = quadfmu.simulate(ctrl, stop_time=5.0, initial={"Z": 1.0, "Xdot": 0.5})

Both read the measured state from the FMU's outputs X Y Z phi theta psi Xdot Ydot Zdot p q r
(the hybrid state of eq. 27), compute the controls U1..U4 (eqs. 16, 18-20) and turn them into
rotor speeds with `rpm_from_controls`, the paper's mixer solved for ω². Gains belong to the
controller, not to the vehicle: the vehicle parameters (mass, inertia, b, l, d) only convert
the gains' accelerations into forces and torques and the controls into rotor speeds. The
guide is docs/control.md.

With motors and battery (input_mode 2) the FMU takes throttles, not rotor speeds: wrap
either controller in `Throttled` (quadfmu.motors), which turns its speeds into throttles
through the inverse motor model at the measured V_batt::

    ctrl = Throttled(LQR("f450", setpoint=Setpoint(Z=1.0)), "f450")
    result = quadfmu.simulate(throttle=ctrl, parameter_set="f450", stop_time=5.0)
"""

from __future__ import annotations

from quadfmu.control.defaults import fmu_parameter_defaults as fmu_parameter_defaults
from quadfmu.control.lqr import LQR as LQR
from quadfmu.control.lqr import CruiseSpeeds as CruiseSpeeds
from quadfmu.control.lqr import LQRWeights as LQRWeights
from quadfmu.control.lqr import lqr_gain as lqr_gain
from quadfmu.control.pid import CascadedPID as CascadedPID
from quadfmu.control.pid import LoopGains as LoopGains
from quadfmu.control.pid import PIDGains as PIDGains
from quadfmu.control.reference_loop import closed_loop_reference as closed_loop_reference
from quadfmu.control.shared import DEFAULT_MAX_RPM_OVER_HOVER as DEFAULT_MAX_RPM_OVER_HOVER
from quadfmu.control.shared import Setpoint as Setpoint
from quadfmu.control.shared import limit_yaw as limit_yaw
from quadfmu.control.shared import measured_state as measured_state
from quadfmu.control.shared import rpm_from_controls as rpm_from_controls
from quadfmu.control.shared import wrap_angle as wrap_angle
from quadfmu.model.linearization import linearize as linearize
from quadfmu.model.motors import Throttled as Throttled  # input_mode 2: see the module docstring
from quadfmu.model.vehicle import LAYOUTS as LAYOUTS
from quadfmu.model.vehicle import RPM_PER_RAD_S as RPM_PER_RAD_S
from quadfmu.model.vehicle import STATE_NAMES as STATE_NAMES  # the measured state, in this order
from quadfmu.model.vehicle import X_ARM as X_ARM
from quadfmu.model.vehicle import controls_from_omega_squared as controls_from_omega_squared
from quadfmu.model.vehicle import hover_omega as hover_omega
from quadfmu.model.vehicle import layout_of as layout_of
from quadfmu.model.vehicle import omega_squared_from_controls as omega_squared_from_controls
from quadfmu.model.vehicle import vehicle as vehicle
