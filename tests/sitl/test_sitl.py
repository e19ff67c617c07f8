"""`quadfmu sitl` without ArduPilot: hand-made servo packets, the frames, the rotors.

The bridge is driven through Bridge.handle (what the UDP loop calls for each datagram) and,
once, as the command over UDP. tests/sitl/test_sitl_ardupilot.py flies the real ArduCopter.
"""

from __future__ import annotations

import json
import math
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from processes import interrupt, reaped

from quadfmu.fmu.result import read_csv
from quadfmu.sitl import frames, protocol
from quadfmu.sitl.bridge import Bridge
from quadfmu.sitl.plant import Plant

RATE = 1200  # Hz: ArduCopter's SIM_RATE_HZ default, the frame rate of its packets
G = 9.81  # m/s2, the f450 and paper sets' g
IDLE = [1000] * 16  # us: every servo at the bottom of its range (throttle 0)


@pytest.fixture(scope="module")
def plant():
    p = Plant(parameters={"ground": 0})  # f450, motors: free flight from the origin
    yield p
    p.close()


@pytest.fixture
def bridge(plant):
    b = Bridge(plant, port=0)
    plant.reset()
    yield b
    b.close()


def state(reply: bytes) -> dict:
    """A reply as ArduPilot's reader takes it: the text between the newlines, as JSON."""
    assert reply.startswith(b"\n{") and reply.endswith(b"}\n")
    assert b" " not in reply  # ArduPilot's sscanf reads vectors written without spaces
    return json.loads(reply)


def fly(bridge, pwm, frames_: int, start: int = 0, *, magic=protocol.MAGIC_16) -> dict:
    """Sends frames_ frames with these servo outputs; the last reply as a dict."""
    for k in range(start, start + frames_):
        reply = bridge.handle(protocol.servo_packet(k, pwm, frame_rate=RATE, magic=magic))
    return state(reply)


# ---- the packets ------------------------------------------------------------------------


@pytest.mark.parametrize("magic, channels", [(protocol.MAGIC_16, 16), (protocol.MAGIC_32, 32)])
def test_servo_packets_of_both_magics_read_every_channel_in_order(magic, channels):
    pwm = [1000 + 7 * k for k in range(channels)]
    data = protocol.servo_packet(123456, pwm, frame_rate=400, magic=magic)
    assert len(data) == 8 + 2 * channels  # SIM_JSON.cpp's servo_packet_16 / _32
    packet = protocol.parse_servo_packet(data)
    assert (packet.magic, packet.frame_rate, packet.frame_count) == (magic, 400, 123456)
    assert packet.pwm == tuple(pwm)


def test_both_magics_step_the_model_alike(plant):
    """The 32-channel packet drives the same four rotors as the 16-channel one."""
    pwm = [1600, 1500, 1700, 1400]
    replies = []
    for magic in (protocol.MAGIC_16, protocol.MAGIC_32):
        b = Bridge(plant, port=0)
        plant.reset()
        replies.append(fly(b, pwm, 50, magic=magic))
        b.close()
    assert replies[0] == replies[1]
    assert replies[0]["imu"]["gyro"] != [0.0, 0.0, 0.0]  # the uneven rotors turned it


@pytest.mark.parametrize("data, why", [
    (b"", "shorter"),
    (b"\x1aH\xb0\x04", "shorter"),  # 4 bytes of a header
    (protocol.servo_packet(1, IDLE)[:-2], "bytes, got"),  # one channel short
    (protocol.servo_packet(1, IDLE) + b"\x00\x00", "bytes, got"),  # one too many
    (b"\x01\x02" + protocol.servo_packet(1, IDLE)[2:], "magic 513"),  # wrong magic
    (b"GET / HTTP/1.1\r\nHost: x\r\n\r\n", "magic"),  # garbage
    (protocol.servo_packet(1, IDLE, frame_rate=0), "frame_rate 0"),
])
def test_malformed_packets_are_dropped_counted_and_do_not_step(bridge, data, why):
    fly(bridge, IDLE, 3)
    before = bridge.plant.time
    assert bridge.handle(data) is None
    assert bridge.counters.dropped == 1 and why in bridge.counters.last_drop
    assert bridge.plant.time == before
    # and the next good frame is served as if nothing had come between
    assert state(bridge.handle(protocol.servo_packet(3, IDLE)))["timestamp"] == 4 / RATE


def test_each_new_frame_steps_one_over_its_frame_rate(bridge):
    timestamps = [state(bridge.handle(protocol.servo_packet(k, IDLE, frame_rate=RATE)))
                  ["timestamp"] for k in range(5)]
    # t_k = k h exactly as the plant computes it (never accumulated)
    assert timestamps == [k * (1.0 / RATE) for k in range(1, 6)]
    # a new frame rate starts from the time reached
    reply = state(bridge.handle(protocol.servo_packet(5, IDLE, frame_rate=400)))
    assert reply["timestamp"] == pytest.approx(5 / RATE + 1 / 400, rel=1e-12)
    assert bridge.counters.frames == 6


def test_a_repeated_frame_is_answered_again_without_stepping(bridge):
    pwm = [1500] * 4
    fly(bridge, pwm, 10)
    last = bridge.handle(protocol.servo_packet(10, pwm))
    time_reached = bridge.plant.time
    again = bridge.handle(protocol.servo_packet(10, [2000] * 4))  # resent: same count
    assert again == last
    assert bridge.plant.time == time_reached
    assert bridge.counters.repeated == 1 and bridge.counters.frames == 11


def test_a_frame_count_going_back_resets_the_vehicle(bridge):
    climb = fly(bridge, [1700] * 4, 600)  # 0.5 s of thrust: it moves
    assert climb["position"][2] < -0.1  # up is negative down
    first = state(bridge.handle(protocol.servo_packet(0, IDLE)))  # ArduPilot restarted
    assert bridge.counters.resets == 1
    assert first["timestamp"] == 1 / RATE
    assert first["position"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-3)  # 1/1200 s of fall
    time_, values = bridge.recording()
    assert len(time_) == 2 and time_[0] == 0.0  # the recording restarted with the vehicle


# ---- frames -------------------------------------------------------------------------------


def test_e_to_ned_and_back():
    # E is east-north-up: east is NED's second axis, north its first, up is -down.
    assert frames.e_to_ned((1.0, 0.0, 0.0)) == (0.0, 1.0, 0.0)
    assert frames.e_to_ned((0.0, 1.0, 0.0)) == (1.0, 0.0, 0.0)
    assert frames.e_to_ned((0.0, 0.0, 1.0)) == (0.0, 0.0, -1.0)
    assert frames.ned_to_e((0.0, -2.0, 0.0)) == (-2.0, 0.0, 0.0)  # west is -X_E
    # B is forward-left-up: left is -right, up is -down.
    assert frames.b_to_frd((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)
    rng = np.random.default_rng(26)
    for v in rng.normal(size=(20, 3)):
        assert frames.ned_to_e(frames.e_to_ned(v)) == tuple(v)
        assert frames.frd_to_b(frames.b_to_frd(v)) == tuple(v)


def test_attitude_in_ned_is_p_r_c_both_ways():
    from quadfmu.model.reference import (
        quaternion_from_rotation,
        rotation_from_quaternion,
        rotation_matrix,
    )

    P = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU -> NED
    C = np.diag([1.0, -1.0, -1.0])  # FLU -> FRD
    rng = np.random.default_rng(7)
    for phi, theta, psi in rng.uniform(-1.2, 1.2, size=(20, 3)):
        R = rotation_matrix(phi, theta, psi)
        q = quaternion_from_rotation(R)
        q_ned = frames.quaternion_to_ned(q)
        # 1e-12: rounding of products of unit-size numbers
        np.testing.assert_allclose(rotation_from_quaternion(q_ned), P @ R @ C, atol=1e-12)
        back = np.array(frames.quaternion_from_ned(q_ned))
        # 1e-15: two products by 1/sqrt(2); the sign of a quaternion is free
        np.testing.assert_allclose(back * np.sign(back @ q), q, atol=1e-15)
    # Level and psi = 0 the nose faces east, ArduPilot's yaw 90 degrees; the model's psi > 0
    # turns it to the left (counter-clockwise seen from above), so ArduPilot's yaw falls
    for psi in (0.0, 0.5, -2.0):
        q = quaternion_from_rotation(rotation_matrix(0.0, 0.0, psi))
        yaw = frames.yaw_of_quaternion_ned(frames.quaternion_to_ned(q))
        assert yaw == pytest.approx(math.remainder(np.pi / 2 - psi, 2 * np.pi))


def test_resting_on_the_ground_reads_plus_g_along_z_b():
    p = Plant()  # f450 with the bridge's defaults: on the ground
    try:
        b = Bridge(p, port=0)
        reply = fly(b, IDLE, 20)
        b.close()
    finally:
        p.close()
    # +g along Z_B is -g along FRD's z; no motion on the ground. 1e-12: rounding.
    assert reply["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -G], abs=1e-12)
    assert reply["position"] == [0.0, 0.0, 0.0] and reply["rng_1"] == 0.0


@pytest.mark.parametrize("formulation", [1, 2])
def test_accel_body_is_the_specific_force_of_the_motion_flown(formulation):
    """f_B = R^T (xi_ddot - g_E) from the derivative, against xi_ddot from the velocities
    the replies carry (central differences), while the vehicle rolls, pitches, yaws and
    climbs: a dropped omega x v_B, a sign or an axis swap fails it."""
    p = Plant(parameters={"ground": 0, "formulation": formulation})
    try:
        b = Bridge(p, port=0)
        replies = []
        for k in range(900):
            pwm = [round(1500 + 150 * math.sin(k / 70)), 1450,
                   round(1550 + 100 * math.cos(k / 50)), 1480]
            replies.append(state(b.handle(protocol.servo_packet(k, pwm))))
        b.close()
    finally:
        p.close()
    h = 1.0 / RATE
    v = np.array([r["velocity"] for r in replies])
    from quadfmu.model.reference import rotation_from_quaternion

    worst = 0.0
    for k in range(300, 899, 37):
        a_ned = (v[k + 1] - v[k - 1]) / (2 * h)
        R = rotation_from_quaternion(replies[k]["quaternion"])  # FRD to NED
        expected = R.T @ (a_ned - np.array([0.0, 0.0, G]))  # g_NED = +g down
        worst = max(worst, float(np.max(np.abs(expected - replies[k]["imu"]["accel_body"]))))
    # The derivative is taken at t_k, the difference spans t_k +- h: they differ by the
    # jerk times h^2/6 (the throttles change once a frame: a few m/s3 here), far below
    # 0.05 m/s2; a dropped term or a sign is of order 1 m/s2 or g.
    assert worst < 0.05
    tilt = max(abs(r["quaternion"][1]) + abs(r["quaternion"][2]) for r in replies)
    assert tilt > 0.05  # it did tilt: the rotation was exercised


# ---- rotors ------------------------------------------------------------------------------


@pytest.mark.parametrize("servo, rotor", [(0, 2), (1, 4), (2, 1), (3, 3)])
def test_each_servo_drives_its_rotor(bridge, servo, rotor):
    pwm = [1000] * 4
    pwm[servo] = 1500
    bridge.handle(protocol.servo_packet(0, pwm))
    assert list(bridge.plant.input_array) == [0.5 if k == rotor else 0.0
                                              for k in range(1, 5)]


@pytest.mark.parametrize("command, axis, sign", [
    # ArduPilot's FRAME_TYPE 6 mixer: positive roll (right side down) raises the left motor
    # (2) over the right (1); positive pitch (nose up) the front (3) over the back (4);
    # positive yaw (clockwise seen from above) the counter-clockwise pair (3, 4) over the
    # clockwise one (1, 2), whose drag turns the body clockwise.
    ("roll", 0, [1400, 1600, 1500, 1500]),
    ("pitch", 1, [1500, 1500, 1600, 1400]),
    ("yaw", 2, [1420, 1420, 1580, 1580]),
])
def test_a_command_turns_the_vehicle_the_way_ardupilot_means(bridge, command, axis, sign):
    reply = fly(bridge, sign, 240)  # 0.2 s
    gyro = reply["imu"]["gyro"]
    assert gyro[axis] > 0.1, f"{command}: gyro {gyro}"
    others = [abs(g) for i, g in enumerate(gyro) if i != axis]
    assert max(others) < 0.1 * gyro[axis]  # about its own axis only


# ---- the command over UDP -----------------------------------------------------------------


def test_sitl_command_serves_udp_records_and_stops_on_ctrl_c(tmp_path):
    csv, rrd = tmp_path / "flight.csv", tmp_path / "flight.rrd"
    rerun = __import__("importlib").util.find_spec("rerun") is not None
    process = subprocess.Popen(
        [sys.executable, "-m", "quadfmu", "sitl", "--port", "0", "--output", str(csv),
         "--outputs", "X,Y,Z,qw,qx,qy,qz,phi,theta,psi", *(["--rrd", str(rrd)] * rerun)],
        stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    with reaped(process):
        line = process.stderr.readline()
        port = int(re.search(r"UDP 127\.0\.0\.1:(\d+)", line).group(1))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ardupilot:
            ardupilot.settimeout(30)  # generous: a busy machine; the reply is immediate
            replies = []
            for k, magic in enumerate([protocol.MAGIC_16, protocol.MAGIC_32] * 3):
                ardupilot.sendto(protocol.servo_packet(k, IDLE, magic=magic),
                                 ("127.0.0.1", port))
                replies.append(state(ardupilot.recv(4096)))  # to the sender's address
            ardupilot.sendto(b"garbage", ("127.0.0.1", port))
            ardupilot.sendto(protocol.servo_packet(6, IDLE), ("127.0.0.1", port))
            last = state(ardupilot.recv(4096))  # the garbage got no reply
        _, err = interrupt(process, timeout=60)
    assert process.returncode == 0, err
    assert [r["timestamp"] for r in replies] == [k / RATE for k in range(1, 7)]
    assert last["timestamp"] == 7 / RATE
    assert "7 frames" in err and "1 malformed packets dropped" in err
    result = read_csv(csv)
    assert len(result) == 8  # the start and seven frames
    assert set(result.names) == {"throttle1", "throttle2", "throttle3", "throttle4",
                                 "X", "Y", "Z", "qw", "qx", "qy", "qz", "phi", "theta", "psi"}
    assert Path(f"{csv}.json").exists()
    if rerun:  # the viewer extra: the recording simulate --rrd writes
        assert rrd.stat().st_size > 0


def test_sitl_command_refuses_a_bad_port():
    done = subprocess.run([sys.executable, "-m", "quadfmu", "sitl", "--port", "70000"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--port must be in [0, 65535], got 70000" in done.stderr


def test_parm_file_sets_the_frame_with_the_papers_spins():
    from quadfmu.sitl import parm_path

    values = {}
    for line in parm_path().read_text().splitlines():
        words = line.split("#", 1)[0].split()
        if words:
            values[words[0]] = float(words[1])
    assert {k: int(values[k]) for k in frames.ARDUPILOT_FRAME} == frames.ARDUPILOT_FRAME
    assert (values["MOT_PWM_MIN"], values["MOT_PWM_MAX"]) == (frames.PWM_MIN, frames.PWM_MAX)


def test_the_live_view_shows_the_vehicle_where_the_bridge_has_it(plant):
    pytest.importorskip("viser")
    from quadfmu.viewer.sitl_view import LiveView

    view = LiveView(plant.parameters, port=0)
    try:
        b = Bridge(plant, port=0, view=view)
        plant.reset()
        fly(b, [1700] * 4, 600)  # 0.5 s of climb
        b.close()
        view.draw()
        X, Y, Z = plant.values[:3]
        # float32 on the way to the scene: 1e-6 relative
        np.testing.assert_allclose(view.scene.vehicle.position, [X, Y, Z], rtol=1e-6)
        assert Z > 0.1 and len(view._points) > 10  # it climbed, and the trail grew
    finally:
        view.close()


def test_arducopter_instances_are_claimed_once_and_skip_ports_in_use(tmp_path):
    from quadfmu.sitl.instances import TCP_PORTS, claim_instance

    # Claims in tmp_path: other sessions' claims (in the temporary folder) stay apart.
    with claim_instance(tmp_path) as first, claim_instance(tmp_path) as second:
        assert first.number != second.number  # a held claim is not handed out again
        taken = first.number
    # Released, the same number is free again, unless one of its ports is in use: hold
    # its MAVLink port as a SITL started without a claim would.
    with socket.socket() as squatter:
        try:
            squatter.bind(("0.0.0.0", TCP_PORTS[0] + 10 * taken))
        except OSError:
            pass  # someone else's SITL took it meanwhile: in use all the same
        squatter.listen()
        with claim_instance(tmp_path) as third:
            assert third.number != taken


def test_the_c_frame_writes_the_reply_of_frames_py_and_protocol_py():
    """quad_sitl.c's conversions and numbers against the Python ones (frames.py, state_line)
    over a tumbling climb: a sign, a swapped axis or a motor out of order in C fails it."""
    p = Plant(parameters={"ground": 1})  # on the ground first: rng_1 is sent
    try:
        b = Bridge(p, port=0)
        highest, tilt = 0.0, 0.0
        for k in range(1500):
            pwm = [round(1600 + 150 * math.sin(k / 70)), 1650,
                   round(1650 + 100 * math.cos(k / 50)), 1580]
            fast = state(b.handle(protocol.servo_packet(k, pwm)))
            highest = min(highest, fast["position"][2])  # NED: up is negative
            tilt = max(tilt, abs(fast["quaternion"][1]) + abs(fast["quaternion"][2]))
            if k % 50 == 0:
                slow = json.loads(b.reference_reply())
                assert list(fast) == list(slow) and list(fast["imu"]) == list(slow["imu"])
                # ArduPilot reads the timestamp and the position into doubles: exactly
                assert fast["timestamp"] == slow["timestamp"]
                assert fast["position"] == slow["position"]
                # and the rest into floats: 9 significant digits give the float of the
                # double, or (where the double lies within 1e-9 of halfway between two
                # floats, a few per cent of numbers) the one next to it
                rpm_fast, rpm_slow = fast["motor"]["rpm"], slow["motor"]["rpm"]
                for ours, theirs in [(fast[key], slow[key])
                                     for key in ("velocity", "quaternion", "rng_1")] + \
                        [(fast["imu"][key], slow["imu"][key])
                         for key in ("gyro", "accel_body")] + [(rpm_fast, rpm_slow)]:
                    single = np.float32(theirs)
                    assert np.all(np.abs(np.float32(ours) - single) <= np.abs(np.spacing(single)))
        b.close()
    finally:
        p.close()
    assert highest < -0.5 and tilt > 0.05  # it climbed and tilted: every term exercised


class _Pushes:
    """A stand-in for the live view: what the bridge pushed."""

    def __init__(self) -> None:
        self.times = []

    def push(self, t, names, values) -> None:
        self.times.append(t)


@pytest.mark.parametrize("view", [None, _Pushes()], ids=["c-loop", "python-loop"])
def test_serve_answers_over_udp_as_handle_does_and_stops(plant, view):
    """serve's two loops (C's; Python's, which the live view takes) against handle: the same
    replies, the garbage dropped, the reset served, and stop() from another thread ends it."""
    import threading

    sent = [protocol.servo_packet(k, [1600, 1500, 1650, 1450]) for k in range(50)]
    sent[20:20] = [b"garbage", sent[19]]  # a malformed packet, then a repeated frame
    sent += [protocol.servo_packet(0, IDLE)]  # ArduPilot restarted
    plant.reset()
    reference = Bridge(plant, port=0)
    expected = [r for r in map(reference.handle, sent) if r is not None]
    reference.close()
    plant.reset()
    bridge = Bridge(plant, port=0, view=view)
    loop = threading.Thread(target=bridge.serve)
    loop.start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as ardupilot:
            ardupilot.settimeout(30)  # generous: a busy machine; the reply is immediate
            got = []
            for packet in sent:
                ardupilot.sendto(packet, bridge.address)
                if packet != b"garbage":
                    got.append(ardupilot.recv(4096))
    finally:
        bridge.stop()
        loop.join(30)  # it looks at the stop flag every POLL = 0.1 s without packets
    assert not loop.is_alive()
    assert got == expected
    c = bridge.counters
    assert (c.frames, c.repeated, c.resets, c.dropped) == (51, 1, 1, 1)
    assert c.cpu > 0.0 and c.wall > 0.0
    if view is not None:
        assert len(view.times) == 51 + 1 + 2  # every answer (the repeat too), two starts


def test_a_frame_log_that_cannot_be_written_is_said_not_left_short(plant):
    if not Path("/dev/full").exists():
        pytest.skip("needs Linux's /dev/full (every write fails: no space left)")
    plant.reset()
    bridge = Bridge(plant, port=0, frame_log=Path("/dev/full"))
    fly(bridge, IDLE, 200)  # more than stdio's buffer: the writes fail on the way
    bridge.close()
    assert bridge.frame_log_failed  # quadfmu sitl says so, after the other recordings
