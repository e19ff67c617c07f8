"""The viser scene, playback, live flight and `quadfmu view` as a user runs it.

Server-side: scene nodes and their poses, pose updates reaching a real websocket client,
live mode reacting to a slider; plus the mixer, the trajectory sources and the CLI as a
subprocess. Browser rendering is in test_viewer_browser.py.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from processes import interrupt, reaped

viser = pytest.importorskip("viser", reason="viser is in the 'viewer' extra")

from quadfmu.errors import OptionError  # noqa: E402
from quadfmu.model import reference  # noqa: E402
from quadfmu.model.paper import CASES  # noqa: E402
from quadfmu.model.vehicle import controls_from_omega_squared  # noqa: E402
from quadfmu.viewer import app  # noqa: E402
from quadfmu.viewer.cli import add_view_arguments, run_view  # noqa: E402
from quadfmu.viewer.frames import (  # noqa: E402
    CCW,
    CW,
    ROTORS,
    SPIN_COLOURS,
    quaternion_from_euler,
    rotate,
    rotor_positions_B,
)
from quadfmu.viewer.live import LiveFlight  # noqa: E402
from quadfmu.viewer.meshes import body_mesh, spin_arcs  # noqa: E402
from quadfmu.viewer.playback import Player  # noqa: E402
from quadfmu.viewer.scene import ARM_COLOUR, NODES_PER_VEHICLE, QuadScene  # noqa: E402
from quadfmu.viewer.thrust import rotor_thrusts  # noqa: E402
from quadfmu.viewer.trails import MAX_PATH_POINTS, TRAIL_CHUNK, GrowingTrail, Trail  # noqa: E402
from quadfmu.viewer.trajectory import (  # noqa: E402
    Trajectory,
    TrajectoryError,
    from_result,
    load_parameter_set,
    read_csv,
    simulate_run,
)

REPO = Path(__file__).resolve().parents[2]
PARAMS = load_parameter_set("paper")
# The bound on a wait for a condition (a server up, a message, a client), s: each holds
# within a second on a quiet machine; two minutes means a bug, not a busy machine (at load
# 10-20 on the 2-core machine a browser or a subprocess took tens of seconds).
PATIENCE = 120.0
# Poses travel as float32 on the wire and in viser's handles: 1e-6 relative is float32's
# resolution (~6e-8) with margin.
POSE_RTOL, POSE_ATOL = 1e-6, 1e-6


@pytest.fixture(scope="module")
def case2(fmu_path):
    return simulate_run(CASES[2], fmu=fmu_path, label="case 2")


@pytest.fixture
def server():
    s = app.start_server("127.0.0.1", 0)
    yield s
    app.stop_server(s)


# -- the paper's controls -------------------------------------------------------------------
def test_thrust_arrows_add_up_to_the_fmus_total_thrust(case2):
    rpm = np.column_stack([case2[n] for n in ("n1", "n2", "n3", "n4")])
    arrows = rotor_thrusts(rpm, PARAMS["b"])
    # U1 is the FMU's own mixer (eq. 16); the arrows are its four summands, the same
    # squares in double precision: agreement to rounding.
    np.testing.assert_allclose(arrows.sum(axis=1), case2["U1"], rtol=1e-12)
    # Case 2 rolls by U2 = b·l·(ω4² − ω2²) > 0 (eq. 18): rotor 4's arrow is the longer.
    assert np.all(arrows[:, 3] > arrows[:, 1])


def test_quaternion_from_euler_is_the_rotation_of_eq_7():
    phi, theta, psi = 0.3, -0.2, 1.1
    R = reference.rotation_matrix(phi, theta, psi)
    q = quaternion_from_euler(phi, theta, psi)
    # Both are closed-form double-precision expressions of the same rotation.
    np.testing.assert_allclose(rotate(q, np.eye(3)), R.T, atol=1e-12)


# -- trajectories from any source ----------------------------------------------------------
def test_from_result_takes_items_attributes_and_fmpy_results(case2):
    class ByAttribute:
        time = case2.time
        parameters = {"l": {"value": 0.3, "unit": "m"}}

        def __getattr__(self, name):
            try:
                return case2.values[name]
            except KeyError:
                raise AttributeError(name) from None

    by_item = {"time": case2.time, **{n: case2[n] for n in ("X", "Y", "Z", "qw", "qx", "qy", "qz")}}
    for source in (ByAttribute(), by_item):
        t = from_result(source)
        np.testing.assert_array_equal(t["Y"], case2["Y"])
        np.testing.assert_array_equal(t["qx"], case2["qx"])
    assert from_result(ByAttribute()).parameters["l"] == 0.3
    assert not from_result(by_item).has("n1")  # absent rotor speeds stay absent


def test_read_csv_takes_quadfmu_columns_with_or_without_rpm(tmp_path, case2):
    names = ["time", "X", "Y", "Z", "phi", "theta", "psi", "qw", "qx", "qy", "qz", "U1"]
    path = tmp_path / "run.csv"
    rows = np.column_stack([case2[n] for n in names])
    header = ",".join(f'"{n}"' for n in names)
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.17g")
    t = read_csv(path)
    assert len(t) == len(case2) and not t.has("n1", "n2", "n3", "n4")
    np.testing.assert_array_equal(t["Y"], case2["Y"])  # %.17g round-trips doubles exactly

    with_rpm = tmp_path / "rpm.csv"
    cols = ["time", "X", "Y", "Z", "phi [deg]", "theta [deg]", "psi [deg]", "n1", "n2", "n3", "n4"]
    data = np.column_stack(
        [case2[n] for n in ("time", "X", "Y", "Z")]
        + [np.degrees(case2[n]) for n in ("phi", "theta", "psi")]
        + [case2[n] for n in ("n1", "n2", "n3", "n4")]
    )
    np.savetxt(with_rpm, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    t = read_csv(with_rpm)
    assert t.has("n1", "n2", "n3", "n4")
    # Degrees back to radians: one multiplication each way, a few ulps.
    np.testing.assert_allclose(t["phi"], case2["phi"], rtol=1e-12, atol=1e-15)
    # No quaternion columns: the attitude comes from the angles by eq. 7.
    np.testing.assert_allclose(t.quaternions(), case2.quaternions(), atol=1e-9)


def test_read_csv_names_the_bad_line_and_column(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time,X,Y,Z,phi,theta,psi\n0,0,0,0,0,0,0\n0.01,0,zero,0,0,0,0\n")
    with pytest.raises(TrajectoryError, match=r"line 3, column 3 \(Y\)"):
        read_csv(path)


# -- the scene -------------------------------------------------------------------------------
def test_scene_has_the_paper_frames_and_rotors(server):
    scene = QuadScene(server, parameters=PARAMS)
    get = server.scene.get_handle_by_name
    for name in ("/earth", "/earth/ground", "/trail", "/path", "/vehicle", "/vehicle/body",
                 "/vehicle/thrust"):
        assert get(name) is not None, name
    l = PARAMS["l"]  # noqa: E741
    expected = {1: ((l, 0, 0), CCW), 2: ((0, -l, 0), CW), 3: ((-l, 0, 0), CCW), 4: ((0, l, 0), CW)}
    vertices, faces, colours = body_mesh(l, ARM_COLOUR)
    for number, (centre, spin) in expected.items():
        # The disc's vertices around the rotor's centre carry its spin colour, and only those.
        near = np.linalg.norm(vertices[:, :2] - centre[:2], axis=1) <= 0.45 * l + 1e-6
        disc = near & (np.linalg.norm(vertices[:, :2], axis=1) > 0.5 * l)
        assert disc.sum() >= 3 * 4 * 16
        tint = tuple(round(0.45 * c + 0.55 * 255) for c in SPIN_COLOURS[spin])  # its arc
        assert {tuple(c) for c in colours[disc]} <= {SPIN_COLOURS[spin], ARM_COLOUR, tint}
        assert SPIN_COLOURS[spin] in {tuple(c) for c in colours[disc]}
        label = get(f"/vehicle/rotor_{number}")
        assert label.text == str(number)
        np.testing.assert_allclose(label.position[:2], centre[:2], atol=1e-6)
    # The arcs turn the way each rotor spins: counter-clockwise seen from above for CCW.
    arcs, arc_colours = spin_arcs(l)
    for centre, spin in expected.values():
        mine = np.all(arc_colours[:, 0] == SPIN_COLOURS[spin], axis=1) & (
            np.linalg.norm(arcs[:, 0, :2] - centre[:2], axis=1) < 0.45 * l)
        a, b = arcs[mine][0, 0, :2] - centre[:2], arcs[mine][0, 1, :2] - centre[:2]
        assert np.sign(a[0] * b[1] - a[1] * b[0]) == spin
    assert SPIN_COLOURS[CCW] != SPIN_COLOURS[CW]
    assert scene.vehicle is get("/vehicle")


def test_an_x_vehicle_is_drawn_with_its_rotors_where_the_x_mixer_puts_them(server):
    """The 'X' configuration's rotors at (l/sqrt 2)(+-1, +-1): their thrusts' moments about
    X_B and Y_B must be the FMU's X mixer's U2 and U3 (quadfmu.control, the mixer of
    phys_mix), for rotor speeds that differ; the body mesh, the labels and the thrust arrows
    of a scene for such a vehicle sit there, and a configuration the FMU lacks is refused."""
    l, b = PARAMS["l"], 3e-5  # noqa: E741
    rotors = rotor_positions_B(l, 2)
    omega_sq = np.array([380.0, 395.0, 410.0, 388.0]) ** 2
    U = controls_from_omega_squared(omega_sq, {**PARAMS, "b": b}, layout="X")
    thrust = b * omega_sq
    np.testing.assert_allclose(thrust @ rotors[:, 1], U[1], rtol=1e-12)  # roll: sum y_i f_i
    np.testing.assert_allclose(-thrust @ rotors[:, 0], U[2], rtol=1e-12)  # pitch: -sum x_i f_i
    np.testing.assert_allclose(np.linalg.norm(rotors[:, :2], axis=1), l)
    scene = QuadScene(server, parameters={**PARAMS, "configuration": 2})
    vertices, _, colours = body_mesh(l, ARM_COLOUR, 2)
    for rotor, centre in zip(ROTORS, rotors, strict=True):
        near = np.linalg.norm(vertices[:, :2] - centre[:2], axis=1) <= 0.45 * l + 1e-6
        assert SPIN_COLOURS[rotor.spin] in {tuple(c) for c in colours[near]}
        label = server.scene.get_handle_by_name(f"/vehicle/rotor_{rotor.number}")
        np.testing.assert_allclose(label.position[:2], centre[:2], atol=1e-6)
    np.testing.assert_allclose(scene._thrust_points(np.ones(4))[:, 0, :2], rotors[:, :2],
                               atol=1e-6)
    with pytest.raises(OptionError, match="configuration must be 1 .* not 3"):
        QuadScene(server, parameters={**PARAMS, "configuration": 3})


def test_each_vehicle_is_a_few_nodes_and_one_pose_moves_it(server, case2):
    """A software-rendered browser pays per node and per draw call: a vehicle is its
    B-frame, one body mesh (spin arcs included), one arrows object of thrust arrows, four
    rotor labels, trail, trail tip and path; a frame of playback changes the B-frame's
    pose, the arrows and the trail's tip, nothing else."""
    runs = [case2, case2]
    scene = QuadScene(server, parameters=PARAMS, labels=["a", "b"])
    names = list(server.scene._handle_from_node_name)
    for suffix in ("", "_2"):
        mine = [n for n in names if n == f"/vehicle{suffix}" or n.startswith(f"/vehicle{suffix}/")
                or n in (f"/trail{suffix}", f"/trail{suffix}/tip", f"/path{suffix}")]
        # + the name label of a compared run
        assert len(mine) == NODES_PER_VEHICLE + 1, mine
    player = Player(server, scene, runs, playing=False, plots=False)
    sent = []
    original = server._websock_server.queue_message
    server._websock_server.queue_message = lambda m: (sent.append(m), original(m))[1]
    try:
        player.seek(2.0)
    finally:
        server._websock_server.queue_message = original
    changed = {getattr(m, "name", None) for m in sent} - {None}
    # The trail's head, whole chunks of it, is not sent again until a chunk fills.
    assert changed <= {"/vehicle", "/vehicle_2", "/vehicle/thrust", "/vehicle_2/thrust",
                       "/trail/tip", "/trail_2/tip"}, changed
    assert {"/vehicle", "/vehicle_2", "/trail/tip"} <= changed


def _distance_to_polyline(points, line):
    """Each point's distance to the nearest segment of the polyline `line`."""
    a, b = line[:-1], line[1:]
    ab = b - a
    length_sq = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    u = np.clip(np.einsum("pij,ij->pi", points[:, None, :] - a[None], ab) / length_sq, 0, 1)
    nearest = a[None] + u[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)


def test_trails_are_decimated_to_half_a_pixel_and_keep_their_ends(server, case2):
    scene = QuadScene(server, parameters=PARAMS)
    # Half a pixel of a view 800 px high at the follow camera's distance (fov 50°).
    distance = np.linalg.norm(scene.camera_offset)
    assert scene.trail_tolerance == pytest.approx(distance * math.tan(math.radians(25)) / 800)
    positions = case2.positions()
    trail = Trail(positions, scene.trail_tolerance)
    assert len(trail.kept) < len(positions) / 10  # a smooth 5 s run: a few dozen points
    for i in (0, 1, 57, 250, len(positions) - 1):
        points = trail.points(i)
        np.testing.assert_array_equal(points[0], positions[0])
        np.testing.assert_array_equal(points[-1], positions[i])
        if i > 0:
            # Every sample so far lies within the tolerance of the trail drawn.
            assert _distance_to_polyline(positions[: i + 1], points).max() \
                <= scene.trail_tolerance * (1 + 1e-9)
    # A live flight's trail, grown a few samples at a time, keeps the same promise.
    growing = GrowingTrail(scene.trail_tolerance)
    for end in range(1, len(positions) + 1, 7):
        points = growing.update(positions[max(0, end - 7):end], end)
        np.testing.assert_array_equal(points[-1], positions[end - 1])
    assert _distance_to_polyline(positions[:end], points).max() <= scene.trail_tolerance * 1.0001
    assert len(points) < len(positions) / 10
    # Played back, the trail node carries the decimated trail to the sample shown.
    player = Player(server, scene, case2, playing=False, plots=False)
    player.seek(3.0)
    drawn = server.scene.get_handle_by_name("/trail/tip").points
    np.testing.assert_allclose(drawn[-1, 1], positions[case2.index_at(3.0)], atol=1e-6)
    assert len(drawn) < case2.index_at(3.0) / 10
    # A long trail comes in chunks: the head changes only every TRAIL_CHUNK kept points,
    # the tip, fewer than that, every frame; together they are the trail.
    long = Trail(np.column_stack([np.cos(np.linspace(0, 60, 20001)),
                                  np.sin(np.linspace(0, 60, 20001)), np.zeros(20001)]),
                 scene.trail_tolerance)
    assert len(long.kept) > 3 * TRAIL_CHUNK
    heads = set()
    for i in range(0, 20001, 97):
        head, tip = long.split(i)
        np.testing.assert_array_equal(np.vstack([head[:-1], tip]), long.points(i))
        np.testing.assert_array_equal(head[-1], tip[0])
        assert (len(head) - 1) % TRAIL_CHUNK == 0 and len(tip) <= TRAIL_CHUNK + 2
        heads.add(len(head))
    assert len(heads) == len(long.kept) // TRAIL_CHUNK + (len(long.kept) % TRAIL_CHUNK > 0)
    # Its faint whole path is coarser, MAX_PATH_POINTS at most, from its start to its end.
    scene.set_path(long.positions)
    path = server.scene.get_handle_by_name("/path").points
    assert len(path) < MAX_PATH_POINTS
    np.testing.assert_allclose(path[0, 0], long.positions[0], atol=1e-6)
    np.testing.assert_allclose(path[-1, 1], long.positions[-1], atol=1e-6)


def test_playback_puts_the_vehicle_at_each_sample(server, case2):
    scene = QuadScene(server, parameters=PARAMS)
    player = Player(server, scene, case2, playing=False)
    for t in (0.0, 1.0, 2.5, 5.0):
        player.seek(t)
        i = case2.index_at(t)
        vehicle = server.scene.get_handle_by_name("/vehicle")
        np.testing.assert_allclose(vehicle.position, case2.positions()[i], rtol=POSE_RTOL,
                                   atol=POSE_ATOL)
        np.testing.assert_allclose(vehicle.wxyz, case2.quaternions()[i], rtol=POSE_RTOL,
                                   atol=POSE_ATOL)
        # The trail runs from the start to the vehicle.
        trail = server.scene.get_handle_by_name("/trail/tip").points
        np.testing.assert_allclose(trail[-1, 1], case2.positions()[i], atol=1e-5)
        # Thrust arrows are b·ω² long, times the scene's scale; rotor 4 > rotor 2 in case 2.
        arrows = server.scene.get_handle_by_name("/vehicle/thrust").points
        lengths = arrows[:, 1, 2] - arrows[:, 0, 2]
        f = rotor_thrusts([case2[n][i] for n in ("n1", "n2", "n3", "n4")], PARAMS["b"])
        np.testing.assert_allclose(lengths, f * scene.thrust_scale, rtol=1e-6)
        assert lengths[3] > lengths[1]
        text = player.readouts.markdown.content
        assert f"{case2.time[i]:.2f} s" in text
        assert f"{math.degrees(case2['phi'][i]):.2f}" in text
        assert "3761.0" in text and "3759.0" in text


def test_playback_clock_plays_pauses_loops_and_scrubs(server, case2):
    scene = QuadScene(server, parameters=PARAMS)
    player = Player(server, scene, case2, playing=False, speed=4.0)
    started = time.monotonic()
    player.play()
    time.sleep(0.25)
    t = player.now()
    elapsed = time.monotonic() - started
    # 4× the wall-clock time between play() and now(): at least the 0.25 s slept, more on a
    # busy machine, so the bounds are that interval's, not fixed ones.
    assert 4 * 0.25 <= t <= 4 * elapsed
    player.pause()
    frozen = player.now()
    time.sleep(0.1)
    assert player.now() == frozen
    player.seek(4.99)
    player.play()
    time.sleep(0.1)
    player.tick()  # past the end: loops to the start
    assert player.now() < 1.0 and player.playing
    player.loop_checkbox.value = False
    player.seek(4.99)
    time.sleep(0.1)
    player.tick()
    assert not player.playing and player.now() == pytest.approx(case2.time[-1])


def _decode_viser_frame(data: bytes) -> list[dict]:
    """viser's wire format: sizes of the msgpack payload, zstd-compressed msgpack, buffers."""
    import msgspec
    import zstandard

    inner_size = int.from_bytes(data[0:8], "little")
    compressed_size = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(
        data[16 : 16 + compressed_size], max_output_size=inner_size
    )
    return msgspec.msgpack.decode(inner)["messages"]


def test_pose_updates_reach_a_websocket_client(server, case2):
    from websockets.sync.client import connect

    scene = QuadScene(server, parameters=PARAMS)
    player = Player(server, scene, case2, playing=False)
    url = f"ws://127.0.0.1:{server.get_port()}"
    with connect(url, subprotocols=[f"viser-v{viser.__version__}"],
                 open_timeout=PATIENCE) as ws:
        deadline = time.monotonic() + PATIENCE

        def messages():
            while time.monotonic() < deadline:
                frame = ws.recv(timeout=max(deadline - time.monotonic(), 0.1))
                yield from _decode_viser_frame(frame)

        # First the server replays the scene as it stands; wait for the end of that.
        for message in messages():
            if message.get("type") == "ReplayDoneMessage":
                break
        else:
            pytest.fail("the scene replay never finished")
        # Then a change of pose must arrive as an update.
        player.seek(3.0)
        target = case2.positions()[case2.index_at(3.0)]
        for message in messages():
            if message.get("type") == "SetPositionMessage" and message["name"] == "/vehicle":
                if np.allclose(message["position"], target, rtol=POSE_RTOL, atol=POSE_ATOL):
                    break
        else:
            pytest.fail("no /vehicle pose update with the t = 3 s position arrived")


# -- live flight -------------------------------------------------------------------------------
@contextlib.contextmanager
def live_flight(server, fmu_path, parameters=PARAMS):
    """The viewer's live flight of `parameters` over a new scene, closed after the block."""
    flight = LiveFlight(server, QuadScene(server, parameters=parameters), parameters=parameters,
                        fmu_path=fmu_path)
    try:
        yield flight
    finally:
        flight.close()


def test_live_flight_reacts_to_an_rpm_slider(server, fmu_path):
    with live_flight(server, fmu_path) as flight:
        for _ in range(100):
            flight.step_once()
        level = flight.history()
        # Hover: 1 s without a torque leaves the attitude level to rounding.
        assert abs(level["phi"][-1]) < 1e-9
        # A user drags n4 up and n2 down: a roll torque (eq. 18).
        flight.rpm_sliders[1].value = 3740.0
        flight.rpm_sliders[3].value = 3780.0
        assert flight.rpm == (flight.hover, 3740.0, flight.hover, 3780.0)
        flight.step_once()
        flight.draw()
        # The mixer's sliders show the FMU's own U1..U4 once a step has flown the speeds
        # (U2 to the slider's 1e-5 N·m step).
        assert flight.u_sliders[1].value > 0
        assert flight.u_sliders[1].value == pytest.approx(flight.history()["U2"][-1], abs=1e-5)
        for _ in range(99):
            flight.step_once()
        rolled = flight.history()
        assert rolled["phi"][-1] > 1e-3 and rolled["Y"][-1] < level["Y"][-1]
        assert rolled["n4"][-1] == 3780.0
        assert server.scene.get_handle_by_name("/vehicle").position is not None


def test_live_mixer_slider_sets_rotor_speeds_by_the_paper(server, fmu_path):
    with live_flight(server, fmu_path) as flight:
        # U from the reference model (the independent oracle of eqs. 16, 18-20).
        U = reference.controls(reference.omega_from_rpm(np.array(CASES[4])), PARAMS)
        for slider, u in zip(flight.u_sliders, U, strict=True):
            slider.value = float(u)
        # The U sliders' steps (1e-3 N, 1e-6 N·m) round U; the rotor speeds follow within
        # 0.05 rpm, far below the ±1 rpm of Table 1.
        np.testing.assert_allclose(flight.rpm, CASES[4], atol=0.05)
        flight.reset()
        assert flight.stepper.time == 0.0 and len(flight.history()) == 1


def test_live_mixer_sliders_fly_an_x_frame_through_its_own_mixer(server, fmu_path):
    from quadfmu.model.vehicle import controls_from_omega_squared

    x_frame = {**PARAMS, "configuration": 2}
    with live_flight(server, fmu_path, x_frame) as flight:
        assert not any(slider.disabled for slider in flight.u_sliders)
        # Uneven speeds (a roll, a pitch and a yaw torque at once) through the X frame's
        # mixer: the U a user would set for them.
        rpm = np.array([3790.0, 3745.0, 3770.0, 3752.0])
        omega_sq = reference.omega_from_rpm(rpm) ** 2
        U = controls_from_omega_squared(omega_sq, PARAMS, layout="X")
        for slider, u in zip(flight.u_sliders, U, strict=True):
            slider.value = float(u)
        # The sliders' steps round U (1e-3 N, 1e-5 and 1e-6 N·m): 0.1 rpm.
        np.testing.assert_allclose(flight.rpm, rpm, atol=0.1)
        flight.step_once()
        flight.draw()
        # The FMU's own U1..U4 of those speeds, flown in its X frame, are what was asked.
        flown = flight.history()
        np.testing.assert_allclose([flown[n][-1] for n in ("U1", "U2", "U3", "U4")], U,
                                   rtol=1e-3, atol=2e-6)


def test_live_flight_steps_in_real_time_and_pauses(server, fmu_path):
    with live_flight(server, fmu_path) as flight:
        h = flight.stepper.step
        started = time.monotonic()
        flight.start()
        # It flies (until 0.3 s of flight; PATIENCE bounds a thread that never starts) ...
        deadline = started + PATIENCE
        while flight.stepper.time < 0.3 and time.monotonic() < deadline:
            time.sleep(0.01)
        t = flight.stepper.time
        elapsed = time.monotonic() - started
        assert t >= 0.3
        # ... and never ahead of the wall clock at 1× (a step starts when it is due). A busy
        # machine can only make it later, which the flight catches up or drops (MAX_LAG).
        assert t <= elapsed + h + 1e-9
        flight.toggle_pause()
        t_paused = flight.stepper.time
        # Paused: at most the one step the flight's thread had begun (it waits for the lock
        # toggle_pause held), however late the thread runs it; after that, nothing.
        time.sleep(0.3)
        first_look = flight.stepper.time
        time.sleep(0.3)
        assert first_look - t_paused <= h + 1e-9
        assert flight.stepper.time - t_paused <= h + 1e-9


# -- the command -------------------------------------------------------------------------------
def _args(*argv):
    return add_view_arguments(argparse.ArgumentParser()).parse_args(list(argv))


def test_run_view_without_a_source_fails_with_one_line(capsys):
    assert run_view(_args()) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--case" in err and "--live" in err


def test_pixel_ratio_goes_into_the_url_printed_and_a_bad_one_fails_in_one_line(capsys):
    import contextlib
    import io
    import threading

    stop = threading.Event()
    printed = io.StringIO()
    args = _args("--case", "2", "--stop-time", "0.2", "--port", "0", "--pixel-ratio", "0.5")
    with contextlib.redirect_stdout(printed):
        thread = threading.Thread(target=run_view, args=(args,), kwargs={"stop": stop})
        thread.start()
        deadline = time.monotonic() + PATIENCE
        while "http://" not in printed.getvalue() and time.monotonic() < deadline:
            time.sleep(0.05)
        stop.set()
        thread.join(timeout=10)
    assert "/?fixedDpr=0.5 " in printed.getvalue(), printed.getvalue()
    assert run_view(_args("--case", "2", "--pixel-ratio", "0")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--pixel-ratio must lie in [0.1, 4], got 0" in err


def test_run_view_uses_the_result_loader_and_exports(tmp_path, case2):
    calls = []

    def loader(case):
        calls.append(case)
        return {"time": case2.time, **case2.values}

    def loader_with_options(case, **options):
        calls.append((case, options))
        return {"time": case2.time, **case2.values}

    out = tmp_path / "case2.viser"
    assert run_view(_args("--case", "2", "--export", str(out)), loader) == 0
    assert calls == [2] and out.stat().st_size > 1000
    argv = ("--case", "3", "--stop-time", "2", "--param-set", "os4", "--export", str(out))
    assert run_view(_args(*argv), loader_with_options) == 0
    assert calls[1] == (3, {"stop_time": 2.0, "step": 0.01, "parameter_set": "os4"})


def test_a_comparison_exports_as_a_page_with_its_legend_and_plots_and_as_rrd(tmp_path, case2,
                                                                            fmu_path):
    case3 = simulate_run(CASES[3], fmu=fmu_path, stop_time=1.0, label="case 3")
    csv = tmp_path / "case3.csv"
    names = ["time", "X", "Y", "Z", "phi", "theta", "psi", "n1", "n2", "n3", "n4"]
    np.savetxt(csv, np.column_stack([case3[n] for n in names]), delimiter=",",
               header=",".join(names), comments="", fmt="%.17g")
    page = tmp_path / "compare.html"
    # A CSV and a case mixed, as a user types them.
    assert run_view(_args(str(csv), "--case", "2", "--stop-time", "1", "--export",
                          str(page))) == 0
    text = page.read_text(encoding="utf-8")
    overlay = text[text.index('id="quadfmu-overlay"'):]
    legend = overlay[overlay.index('class="quadfmu-legend"'):overlay.index('class="quadfmu-plot"')]
    assert "case3.csv" in legend and "case 2" in legend and legend.count("■■") == 2
    assert overlay.count('class="quadfmu-plot"') == 4  # attitude, position, rpm, controls
    assert "Fig. 8 fit" in overlay and "Fig. 11 fit" in overlay  # both cases' fits
    rrd = tmp_path / "compare.rrd"
    assert run_view(_args("--case", "2", "--case", "4", "--stop-time", "1", "--export",
                          str(rrd))) == 0
    assert rrd.stat().st_size > 1000


def test_export_refuses_the_serving_options_it_would_ignore(tmp_path, capsys):
    # An exported page plays in its own player: --speed 20 or --paused used to be dropped
    # without a word.
    out = tmp_path / "x.html"
    for argv, named in ((("--speed", "20"), "--speed"), (("--no-loop",), "--no-loop"),
                        (("--paused", "--port", "0"), "--port and --paused"),
                        (("--pixel-ratio", "0.5"), "--pixel-ratio")):
        assert run_view(_args("--case", "2", *argv, "--export", str(out))) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{named}: for serving a run" in err, err
        assert str(out) in err and not out.exists()


def test_run_view_names_a_bad_mix_of_sources_in_one_line(tmp_path, capsys):
    for argv, words in ((("--live", "a.csv"), "--live"), (("--sweep", str(tmp_path)), "manifest"),
                        (("--case", "2", "--sweep", str(tmp_path)), "--sweep"),
                        (("--case", "2", "--colour-by", "m"), "--colour-by")):
        assert run_view(_args(*argv)) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, err


def test_read_csv_takes_the_runs_parameters_from_its_metadata(tmp_path, case2):
    import json

    path = tmp_path / "run.csv"
    names = ["time", "X", "Y", "Z", "qw", "qx", "qy", "qz"]
    np.savetxt(path, np.column_stack([case2[n] for n in names]), delimiter=",",
               header=",".join(names), comments="", fmt="%.17g")
    (tmp_path / "run.csv.json").write_text(json.dumps({"format": "quadfmu-result/1",
                                                       "parameters": {"l": 0.4, "b": 2e-5}}))
    t = read_csv(path, parameters=PARAMS)
    assert t.parameters["l"] == 0.4 and t.parameters["m"] == PARAMS["m"]


def _start_view(command, *argv):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", *command, *argv, "--port", "0"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )


def _read_url(proc, timeout=PATIENCE) -> str:
    import re
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not sel.select(timeout=0.5):
            if proc.poll() is not None:
                break
            continue
        line = proc.stdout.readline()
        match = re.search(r"(http://\S+/)", line)
        if match:
            return match.group(1)
    proc.kill()
    raise AssertionError(f"no URL printed; stderr: {proc.stderr.read()}")


@pytest.mark.parametrize(
    ("command", "source"),
    [(("quadfmu.viewer",), ("--case", "2")), (("quadfmu.viewer",), ("--live",)),
     (("quadfmu", "view"), ("--case", "2"))],
    ids=["python -m quadfmu.viewer --case", "python -m quadfmu.viewer --live",
         "quadfmu view --case"],
)
def test_view_command_serves_on_loopback_and_stops_on_sigint(command, source):
    import urllib.request

    with reaped(_start_view(command, *source)) as proc:
        url = _read_url(proc)
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.status == 200 and b"<html" in response.read(4096).lower()
        out, err = interrupt(proc, timeout=15)
    assert proc.returncode == 0, err
    assert "stopped" in out
    # The server is closed: nothing listens on its port any more.
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=2)


def test_trajectory_rejects_runs_it_cannot_show():
    with pytest.raises(TrajectoryError, match="position"):
        Trajectory(np.arange(3.0), {"X": np.zeros(3)})
    with pytest.raises(TrajectoryError, match="attitude"):
        Trajectory(np.arange(3.0), {n: np.zeros(3) for n in ("X", "Y", "Z")})


def test_follow_keeps_a_browsers_orbit_and_whole_run_view_stops_it(server, case2):
    from websockets.sync.client import connect

    scene = QuadScene(server, parameters=PARAMS)
    player = Player(server, scene, case2, playing=False)
    url = f"ws://127.0.0.1:{server.get_port()}"
    with connect(url, subprotocols=[f"viser-v{viser.__version__}"], open_timeout=PATIENCE) as ws:
        # A browser reports its camera; viser registers it then (see ViewerCameraMessage).
        from viser import _messages

        report = _messages.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(-1.0, -1.8, 0.8), look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0), fov=0.9, near=0.01, far=1000.0,
            image_height=600, image_width=800,
        )
        ws.send(_encode(report))
        deadline = time.monotonic() + PATIENCE
        while not server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.02)
        (client,) = server.get_clients().values()
        player.seek(4.0)
        target = case2.positions()[case2.index_at(4.0)]
        # The camera looks at the vehicle, from the default offset (this client had no
        # orbit of its own yet).
        np.testing.assert_allclose(client.camera.look_at, target, atol=1e-6)
        np.testing.assert_allclose(client.camera.position - client.camera.look_at,
                                   scene.camera_offset, atol=1e-6)
        scene.frame_camera(case2.positions())
        assert not scene.follow
        player.seek(1.0)
        assert np.linalg.norm(client.camera.look_at - case2.positions()[case2.index_at(1.0)]) > 1


def _encode(message) -> bytes:
    """A browser's message to the server: plain msgpack of the message's fields."""
    import msgspec

    return msgspec.msgpack.encode(message.as_serializable_dict())


def test_readouts_show_the_battery_only_for_a_run_on_throttles():
    import quadfmu
    from quadfmu.viewer.readouts import readout_markdown
    from quadfmu.viewer.trajectory import from_result

    def last(result):
        return {n: float(v[-1]) for n, v in from_result(result).values.items()}

    throttled = readout_markdown(last(quadfmu.simulate(
        throttle=[0.36] * 4, parameter_set="f450", stop_time=0.2)))
    for row in ("| V_batt | ", "| I_batt | ", "| SoC | ", "| i1 · i2 · i3 · i4 | ",
                "| throttle 1 · 2 · 3 · 4 | 0.360 · 0.360 · 0.360 · 0.360"):
        assert row in throttled, row
    plain = readout_markdown(last(quadfmu.simulate([3760.0] * 4, stop_time=0.2)))
    assert "V_batt" not in plain and "throttle" not in plain
