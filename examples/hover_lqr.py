"""Hold hover with the LQR against a disturbance.

The LQR of quadfmu.control holds the vehicle at 1 m above the origin while something knocks
it away: a 0.5 m/s horizontal velocity kick, a 10° tilt, or a horizontal 1 N gust for
0.5 s. Each line says how far it was pushed and when it was back within 1 cm for good.

Every flight is the FMU through quadfmu.simulate: kicks and tilts as initial conditions,
the gust through the FMU's external force inputs Fx_E, Fy_E, Fz_E, which the controller
callable returns next to the rotor speeds.

    python examples/hover_lqr.py
"""

from dataclasses import dataclass, field

import numpy as np

import quadfmu
from quadfmu.control import LQR, Setpoint

HOVER = Setpoint(X=0.0, Y=0.0, Z=1.0)  # m; 1 m up, clear of the ground
TOLERANCE = 0.01  # m, "back at the hover point"


@dataclass(frozen=True)
class Disturbance:
    """What knocks the vehicle off its hover point.

    initial   start values of the FMU's outputs added to the hover state, e.g.
              {"Xdot": 0.5} (m/s) or {"phi": 0.17} (rad)
    force_E   an external force (Fx, Fy, Fz) in N in the earth frame, acting from `start`
              for `duration` s
    """

    name: str
    initial: dict = field(default_factory=dict)
    force_E: tuple[float, float, float] | None = None  # noqa: N815  (_E names the frame)
    start: float = 0.0
    duration: float = 0.0

    def force_at(self, t: float) -> tuple[float, float, float]:
        on = self.force_E is not None and self.start <= t < self.start + self.duration - 1e-9
        return self.force_E if on else (0.0, 0.0, 0.0)


DISTURBANCES = (
    Disturbance("0.5 m/s sideways kick", initial={"Xdot": 0.5}),
    Disturbance("0.5 m/s diagonal kick", initial={"Xdot": 0.35, "Ydot": 0.35}),
    Disturbance("10° roll", initial={"phi": np.radians(10.0)}),
    Disturbance("10° pitch and yaw rate 1 rad/s", initial={"theta": np.radians(10.0), "r": 1.0}),
    Disturbance("1 N gust for 0.5 s", force_E=(1.0, 0.0, 0.0), duration=0.5),
)


def fly(disturbance: Disturbance, *, stop_time: float = 6.0, step: float = 0.01) -> dict:
    """One closed-loop flight: the columns time, X, Y, Z, n1..n4, and where it flew."""
    controller = LQR("paper", setpoint=HOVER)
    initial = {"X": HOVER.X, "Y": HOVER.Y, "Z": HOVER.Z, **disturbance.initial}

    def rotors_and_gust(t, outputs):
        n1, n2, n3, n4 = controller(t, outputs)
        fx, fy, fz = disturbance.force_at(t)
        return {"n1": n1, "n2": n2, "n3": n3, "n4": n4, "Fx_E": fx, "Fy_E": fy, "Fz_E": fz}

    result = quadfmu.simulate(rotors_and_gust, stop_time=stop_time, step=step, initial=initial)
    columns = {name: result[name] for name in result.names}
    columns["time"], columns["where"] = result.time, "FMU"
    columns["saturated_steps"] = controller.saturated_steps
    return columns


def settling(columns: dict) -> tuple[float, float]:
    """(time from which the position stays within TOLERANCE of HOVER, largest error), s, m."""
    error = np.linalg.norm(
        np.column_stack([columns[n] for n in ("X", "Y", "Z")]) - HOVER.position, axis=1)
    outside = np.flatnonzero(error > TOLERANCE)
    if len(outside) == len(error) or (len(outside) and outside[-1] == len(error) - 1):
        return float("inf"), float(error.max())
    back = columns["time"][outside[-1] + 1] if len(outside) else columns["time"][0]
    return float(back), float(error.max())


def main():
    print(f"LQR hover at X, Y, Z = {HOVER.X:g}, {HOVER.Y:g}, {HOVER.Z:g} m; 'back at': from "
          f"then on within {TOLERANCE * 100:.0f} cm")
    print(f"{'disturbance':34} {'flown on':16} {'max error':>10} {'back at':>8} "
          f"{'rpm range':>16} {'clipped':>8}")
    for disturbance in DISTURBANCES:
        columns = fly(disturbance)
        back, worst = settling(columns)
        rpm = np.column_stack([columns[f"n{i}"] for i in range(1, 5)])
        print(f"{disturbance.name:34} {columns['where']:16} {worst * 100:8.1f} cm "
              f"{back:6.2f} s {rpm.min():7.0f}-{rpm.max():<7.0f} "
              f"{columns['saturated_steps']:6d}")


if __name__ == "__main__":
    main()
