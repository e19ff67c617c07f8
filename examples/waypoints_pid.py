"""Fly a few waypoints with the cascaded PID.

The vehicle takes off from hover at 1 m, visits the corners of a 1 m square (turning to
face along each leg) and comes back. The setpoint moves on when the vehicle is within
5 cm of the current waypoint and slower than 0.1 m/s. Prints when each was reached and the
error at the end.

    python examples/waypoints_pid.py
"""

import math

import numpy as np

import quadfmu
from quadfmu.control import CascadedPID, Setpoint, wrap_angle

WAYPOINTS = (
    Setpoint(X=1.0, Y=0.0, Z=1.5, psi=0.0),
    Setpoint(X=1.0, Y=1.0, Z=1.5, psi=math.pi / 2),
    Setpoint(X=0.0, Y=1.0, Z=1.5, psi=math.pi),
    Setpoint(X=0.0, Y=0.0, Z=1.0, psi=-math.pi / 2),
)
REACHED = 0.05  # m, close enough to move on
SLOW = 0.1  # m/s, and slow enough


class WaypointFlight:
    """A callable for quadfmu.simulate: the PID with its setpoint moved along WAYPOINTS."""

    def __init__(self, controller: CascadedPID, waypoints=WAYPOINTS):
        self.controller = controller
        self.waypoints = list(waypoints)
        self.reached: list[float] = []  # time each waypoint was reached, s
        controller.setpoint = self.waypoints[0]

    def __call__(self, t, outputs):
        s = self.controller.setpoint
        position = np.array([outputs["X"], outputs["Y"], outputs["Z"]])
        speed = math.hypot(outputs["Xdot"], outputs["Ydot"], outputs["Zdot"])
        if (len(self.reached) < len(self.waypoints)
                and np.linalg.norm(position - s.position) < REACHED and speed < SLOW):
            self.reached.append(t)
            if len(self.reached) < len(self.waypoints):
                self.controller.setpoint = self.waypoints[len(self.reached)]
        return self.controller(t, outputs)


def main():
    flight = WaypointFlight(CascadedPID("paper"))
    result = quadfmu.simulate(flight, stop_time=16.0, step=0.01, initial={"Z": 1.0})
    for waypoint, t in zip(WAYPOINTS, flight.reached, strict=False):
        print(f"reached X, Y, Z = {waypoint.X:g}, {waypoint.Y:g}, {waypoint.Z:g} m, "
              f"psi = {math.degrees(waypoint.psi):4.0f}° at t = {t:5.2f} s")
    if len(flight.reached) < len(WAYPOINTS):
        print(f"only {len(flight.reached)} of {len(WAYPOINTS)} waypoints reached")
    last = WAYPOINTS[-1]
    end = np.array([result["X"][-1], result["Y"][-1], result["Z"][-1]])
    yaw = math.degrees(wrap_angle(result["psi"][-1] - last.psi))
    rpm = np.column_stack([result[f"n{i}"] for i in range(1, 5)])
    print(f"at t = {result.time[-1]:g} s: {np.linalg.norm(end - last.position) * 1000:.1f} mm "
          f"from the last waypoint, yaw off by {yaw:.3f}°; rotor speeds "
          f"{rpm.min():.0f}-{rpm.max():.0f} rpm, clipped in "
          f"{flight.controller.saturated_steps} of {len(result.time) - 1} steps")


if __name__ == "__main__":
    main()
