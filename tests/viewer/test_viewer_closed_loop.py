"""Closed loop in the viewer's live mode, as a user flies it: the mode dropdown, the
controller dropdown and the setpoint sliders, on the server (no browser).

The tests step the flight themselves with `step_once`, as fast as the machine goes
instead of in real time: the FMU still steps at t_k = k·h and the controller is called at
each t_k, so what they see is what the browser shows, sooner.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("viser", reason="viser is in the 'viewer' extra")

from quadfmu.control import Setpoint  # noqa: E402
from quadfmu.control.closed_loop import SETPOINT_SPEED, YAW_RATE, ClosedLoop  # noqa: E402
from quadfmu.model.paper import CASES  # noqa: E402
from quadfmu.viewer import app  # noqa: E402
from quadfmu.viewer.live import CLOSED_LOOP, OPEN_LOOP, LiveFlight  # noqa: E402
from quadfmu.viewer.scene import QuadScene  # noqa: E402
from quadfmu.viewer.trajectory import load_parameter_set  # noqa: E402

PARAMS = load_parameter_set("paper")
STEP = 0.01  # s, the live flight's communication step
# "Within a few cm": 2 cm is twice the worst error the PID leaves 3 s after a 1.5 m move
# (9 mm, measured; the LQR's is below 0.1 mm), and far below the distance moved.
NEAR = 0.02


@pytest.fixture
def flight(fmu_path):
    flights = []

    def make(parameters=PARAMS, **options):
        server = app.start_server("127.0.0.1", 0)
        flight = LiveFlight(server, QuadScene(server, parameters=parameters),
                            parameters=parameters, fmu_path=fmu_path, **options)
        flights.append((server, flight))
        return flight

    yield make
    for server, flight in flights:
        flight.close()
        app.stop_server(server)


def fly(flight, seconds: float) -> dict[str, np.ndarray]:
    """Steps the flight `seconds` of simulated time; the samples of those steps."""
    samples = [flight.step_once() for _ in range(round(seconds / STEP))]
    return {name: np.array([s[name] for s in samples]) for name in samples[0]}


def close_the_loop(flight, controller: str = "LQR") -> None:
    flight.controller_dropdown.value = controller
    flight.mode_dropdown.value = CLOSED_LOOP


@pytest.mark.parametrize("controller", ["LQR", "PID"])
def test_closed_loop_brings_the_vehicle_to_an_altitude_setpoint(flight, controller):
    flight = flight()
    fly(flight, 0.5)
    close_the_loop(flight, controller)
    assert flight.mode == CLOSED_LOOP
    flight.setpoint_sliders["Z"].value = 1.0
    # 1 m at SETPOINT_SPEED is 1 s of ramp; both controllers settle within 2 s of it.
    fly(flight, 1.0 / SETPOINT_SPEED + 2.0)
    held = fly(flight, 2.0)
    assert np.max(np.abs(held["Z"] - 1.0)) < NEAR
    # Level and over the start all along: a pure climb tilts nothing. 1e-6 m: the
    # controllers' rounding (1e-16 relative per step, fed back for 500 steps) is far below
    # it, and any coupling of Z into X or Y (a sign slip in the mixer) far above.
    assert np.max(np.abs(held["X"])) < 1e-6 and np.max(np.abs(held["Y"])) < 1e-6
    # The rotor sliders are disabled and show what the controller commands.
    flight.draw()
    assert all(slider.disabled for slider in flight.rpm_sliders + flight.u_sliders)
    assert [slider.value for slider in flight.rpm_sliders] == list(flight.rpm)
    assert flight.history()["n1"][-1] == flight.rpm[0]
    assert "closed loop" in flight.status.content and controller in flight.status.content


@pytest.mark.parametrize("controller", ["LQR", "PID"])
def test_position_setpoint_moves_x_and_holds_the_rest(flight, controller):
    flight = flight()
    close_the_loop(flight, controller)
    flight.setpoint_sliders["X"].value = 1.5
    fly(flight, 1.5 / SETPOINT_SPEED + 3.0)
    held = fly(flight, 1.0)
    assert np.max(np.abs(held["X"] - 1.5)) < NEAR
    # Tilting to move sideways costs a little height and drift across; both come back.
    assert np.max(np.abs(held["Y"])) < NEAR and np.max(np.abs(held["Z"])) < NEAR


def test_yaw_setpoint_turns_the_vehicle_the_short_way_round(flight):
    flight = flight()
    close_the_loop(flight)
    flight.setpoint_sliders["psi"].value = -150.0
    fly(flight, math.radians(150.0) / YAW_RATE + 3.0)
    flight.setpoint_sliders["psi"].value = 150.0  # from -150°: 60° through ±180°, not 300°
    turn = fly(flight, math.radians(60.0) / YAW_RATE + 4.0)
    psi = np.degrees(turn["psi"])
    # The turn runs through ±180°, never near 0°: the short way stays above 150° - 10°
    # (the ramp's overshoot is a few degrees); the long way would pass 0°.
    assert np.min(np.abs(psi)) > 140.0
    # 1° is a fifth of the yaw steps (5°) the LQR is redesigned at.
    assert abs(psi[-1] - 150.0) < 1.0
    # Turning on the spot: the position stays put.
    assert np.max(np.hypot(turn["X"], turn["Y"])) < NEAR and np.max(np.abs(turn["Z"])) < NEAR


def test_closing_the_loop_starts_the_setpoint_at_the_vehicle(flight):
    flight = flight(rpm=CASES[2])
    fly(flight, 3.0)  # case 2 rolls the vehicle 11° and it slides towards -Y at 1.9 m/s
    here = flight.history().sample(-1)
    close_the_loop(flight)
    for name in ("X", "Y", "Z"):
        assert flight.setpoint_sliders[name].value == here[name]
    assert flight.setpoint_sliders["psi"].value == pytest.approx(math.degrees(here["psi"]))
    # No slider moved: the controller stops the slide and comes back to where it took over.
    after = fly(flight, 6.0)
    end = np.array([after[n][-1] for n in ("X", "Y", "Z")])
    start = np.array([here[n] for n in ("X", "Y", "Z")])
    assert np.linalg.norm(end - start) < NEAR
    # No tumble on the way: the roll it had (11°) grows by a few degrees while braking,
    # a tumble passes 90°; 30° lies between.
    assert np.max(np.abs(np.degrees(after["phi"]))) < 30.0


@pytest.mark.parametrize("controller", ["LQR", "PID"])
def test_closing_the_loop_on_a_vehicle_flying_off_brakes_it_without_a_tumble(flight, controller):
    # Case 2 left running 5 s: 30° of roll and 8.6 m/s, beyond what the LQR alone recovers.
    flight = flight(rpm=CASES[2])
    fly(flight, 5.0)
    here = flight.history().sample(-1)
    # 8.6 m/s in this run; 8 m/s is well beyond CATCH_SPEED (2 m/s) either way.
    assert math.hypot(here["Xdot"], here["Ydot"], here["Zdot"]) > 8.0
    close_the_loop(flight, controller)
    assert flight.loop.catching is False
    braking = fly(flight, 6.0)
    assert flight.loop.catching is False  # caught and handed over
    tilt = np.degrees(np.arccos(np.cos(braking["phi"]) * np.cos(braking["theta"])))
    # The catching PID limits its tilt to 20°; it starts from 30° and only comes down
    # (0.5° is the rise over the one step before the catch takes hold).
    assert np.max(tilt) <= math.degrees(abs(here["phi"])) + 0.5
    back = fly(flight, 20.0)  # from where it stopped, at SETPOINT_SPEED, to the start point
    end = np.array([back[n][-1] for n in ("X", "Y", "Z")])
    assert np.linalg.norm(end - [here["X"], here["Y"], here["Z"]]) < NEAR


def test_switching_back_to_open_loop_restores_slider_control(flight):
    flight = flight()
    close_the_loop(flight)
    flight.setpoint_sliders["Z"].value = 0.5
    fly(flight, 3.0)
    # In closed loop the rotor sliders are the controller's: a slider moved is ignored.
    flight.rpm_sliders[0].value = 3000.0
    assert flight.rpm[0] != 3000.0
    with pytest.raises(RuntimeError, match="open loop"):
        flight.set_rpm((3760.0,) * 4)
    last = flight.rpm
    flight.mode_dropdown.value = OPEN_LOOP
    assert flight.mode == OPEN_LOOP
    assert not any(slider.disabled for slider in flight.rpm_sliders + flight.u_sliders)
    assert all(slider.disabled for slider in flight.setpoint_sliders.values())
    # Bumpless: the rotors keep the controller's last command until a slider moves.
    assert flight.rpm == last
    assert fly(flight, 0.01)["n1"][-1] == last[0]
    flight.rpm_sliders[1].value = 3700.0
    flight.rpm_sliders[3].value = 3820.0
    rolled = fly(flight, 1.0)
    assert flight.rpm[1] == 3700.0 and rolled["n4"][-1] == 3820.0
    # Less thrust right than left: the paper's roll (eq. 18), no controller levelling it.
    # 1 s of a 120 rpm difference rolls tens of degrees; 5° says it rolled, not drifted.
    assert rolled["phi"][-1] > math.radians(5.0)
    # And the setpoint sliders, disabled, no longer fly anything.
    flight.setpoint_sliders["Z"].value = 3.0
    assert flight.rpm[1] == 3700.0


def test_choosing_the_pid_in_flight_takes_over_without_a_bump(flight):
    flight = flight()
    close_the_loop(flight, "LQR")
    flight.setpoint_sliders["Z"].value = 1.0
    fly(flight, 4.0)
    flight.controller_dropdown.value = "PID"
    assert flight.loop.name == "PID"
    after = fly(flight, 3.0)
    # Both hover at the same setpoint; the hand-over moves the vehicle by millimetres
    # (2 mm seen): 5 mm, a quarter of NEAR, says there was no bump.
    assert np.max(np.abs(after["Z"] - 1.0)) < 0.005
    flight.draw()
    assert "closed loop (PID)" in flight.status.content


def test_reset_in_closed_loop_holds_the_start(flight):
    flight = flight()
    close_the_loop(flight)
    flight.setpoint_sliders["X"].value = 2.0
    fly(flight, 2.0)
    flight.reset()
    assert flight.mode == CLOSED_LOOP and flight.stepper.time == 0.0
    assert flight.loop.target == Setpoint()
    assert flight.setpoint_sliders["X"].value == 0.0
    held = fly(flight, 2.0)
    # Held at the start from rest: only the controller's rounding moves it (1e-6 m, as the
    # climb above).
    assert np.max(np.abs(held["X"])) < 1e-6 and np.max(np.abs(held["Z"])) < 1e-6


def test_closed_loop_flies_a_vehicle_that_hovers_above_8000_rpm(flight):
    # crazyflie2 hovers at 17 785 rpm: the sliders reach twice that, the controllers
    # convert their accelerations by its own mass and inertias.
    flight = flight(parameters=load_parameter_set("crazyflie2"))
    assert flight.rpm_sliders[0].max >= 2.0 * flight.hover
    close_the_loop(flight)
    flight.setpoint_sliders["Z"].value = 1.0
    fly(flight, 1.0 / SETPOINT_SPEED + 3.0)
    assert abs(flight.history()["Z"][-1] - 1.0) < NEAR


# -- the setpoint ------------------------------------------------------------------------
def test_setpoint_moves_toward_the_target_at_its_speed_limit():
    loop = ClosedLoop(PARAMS, step=STEP)
    hover = {name: 0.0 for name in ("X", "Y", "Z", "psi")}
    loop.engage(hover)
    loop.target = Setpoint(X=3.0, Y=4.0, psi=math.radians(170.0))
    for _ in range(100):
        loop.advance()
    s = loop.setpoint
    # 1 s at SETPOINT_SPEED along the line to (3, 4): a fifth of the way. The steps add
    # 100 rounding errors of 1e-16 m.
    assert math.hypot(s.X, s.Y) == pytest.approx(SETPOINT_SPEED, abs=1e-12)
    assert s.Y / s.X == pytest.approx(4.0 / 3.0, rel=1e-12)
    assert s.psi == pytest.approx(YAW_RATE, abs=1e-12)
    for _ in range(1000):
        loop.advance()
    assert loop.setpoint == loop.target  # arrived exactly, not within a step


def test_closed_loop_takes_a_flight_whose_parameters_go_beyond_the_paper():
    # New FMU parameters (drag, rotor lag, ...) travel with the flight's; the controllers
    # take the paper's nine and ignore the rest.
    loop = ClosedLoop({**PARAMS, "drag_lin": 0.1, "tau_rotor": 0.02}, step=STEP)
    assert set(loop.vehicle) == set(PARAMS)
