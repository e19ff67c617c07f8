"""A real ArduCopter flying `quadfmu sitl`, with pymavlink as the ground station.

`fly(...)` starts the bridge (`python -m quadfmu sitl`) and ArduCopter (the binary that
ARDUPILOT_SITL names, or the `arducopter` in the folder it names) in a scratch folder with -w,
flies the mission of issue 26 (GUIDED, arm, take off to 10 m, hold 30 s, 20 m north and
back, land, disarm) and returns what both sides saw. Every wait is on a condition, with a
limit in ArduPilot's own (simulated) time, so a busy machine only makes it slower; both
processes are always stopped, ArduPilot first (README of ../shared/ardupilot: once the
backend is gone SITL ignores SIGTERM).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ENV = "ARDUPILOT_SITL"
SKIP_REASON = (f"set {ENV} to ArduCopter's SITL binary or its folder (.ci/run sets it to "
               "../shared/ardupilot when that exists) to fly the real ArduCopter")

TAKEOFF_ALT = 10.0  # m
HOLD_SECONDS = 30.0  # s of simulated time
NORTH = 20.0  # m
YAW_DEG = 0.0  # ArduPilot's yaw, clockwise from north: north, a quarter turn to the left
# of the start (the model's psi = 0 faces east, ArduPilot's 90 degrees)
YAW_SETTLE = 2.0  # s of ArduPilot's time after its estimate reached YAW_DEG
# s of ArduPilot's time at a waypoint after its estimate came within 0.5 m of it: the
# position controller is still braking onto it then
WAYPOINT_SETTLE = 3.0
# MAVLink's copter modes.
GUIDED, LAND = 4, 9


def arducopter() -> Path | None:
    """The binary ARDUPILOT_SITL names (itself, or `arducopter` in the folder), or None."""
    where = os.environ.get(ENV)
    if not where:
        return None
    path = Path(where)
    if path.is_dir():
        path = path / "arducopter"
    if not path.is_file():
        raise FileNotFoundError(f"{ENV}={where}: no ArduCopter binary there")
    return path


# For the tests only: no dataflash log (CPU and disk the checks do not need), and a faster
# descent below 10 m (LAND_SPEED's 50 cm/s default would take 20 s of the flight).
TEST_PARAMETERS = "LOG_BACKEND_TYPE 0\nLAND_SPEED 150\n"


def defaults(binary: Path, workdir: Path) -> list[Path]:
    """ArduPilot's copter.parm next to the binary, the f450 file quadfmu ships, the tests'."""
    from quadfmu.sitl import parm_path

    mine = workdir / "tests.parm"
    mine.write_text(TEST_PARAMETERS)
    return [binary.parent / "copter.parm", parm_path(), mine]


@dataclass
class Flight:
    """What a flight left: ArduPilot's estimates and the bridge's recording."""

    local: list = field(default_factory=list)  # (t_s, x, y, z) of LOCAL_POSITION_NED
    marks: dict = field(default_factory=dict)  # event -> ArduPilot's time, s
    wall: dict = field(default_factory=dict)  # event -> wall clock (perf_counter), s
    ardupilot_cpu: float = 0.0  # CPU seconds ArduPilot used (user + system)
    bridge_log: str = ""
    ardupilot_log: str = ""
    csv: Path | None = None
    frame_log: Path | None = None
    instance: int | None = None  # ArduPilot's -I
    bridge_port: int | None = None  # the bridge's UDP port, ArduPilot's --sim-port-out


class Mission:
    def __init__(self, connection: str) -> None:
        from pymavlink import mavutil

        self.mavutil = mavutil
        self.link = mavutil.mavlink_connection(connection, source_system=255)
        self.flight = Flight()
        self.t = 0.0  # ArduPilot's time of the last message, s
        self.armed = False
        self.mode = None
        self.yaw = math.nan  # ArduPilot's estimate, rad

    def mark(self, name: str) -> None:
        self.flight.marks[name] = self.t
        self.flight.wall[name] = time.perf_counter()

    def pump(self, timeout: float = 0.5) -> None:
        msg = self.link.recv_match(blocking=True, timeout=timeout)
        while msg is not None:
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.t = msg.time_boot_ms / 1000.0
                self.flight.local.append((self.t, msg.x, msg.y, msg.z))
            elif kind == "ATTITUDE":
                self.t = max(self.t, msg.time_boot_ms / 1000.0)
                self.yaw = msg.yaw
            elif kind == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.type != 6:
                self.armed = bool(msg.base_mode & 128)
                self.mode = msg.custom_mode
            msg = self.link.recv_match(blocking=False)

    def wait(self, condition, limit: float, what: str, every=None) -> None:
        """Until condition() holds, for at most `limit` s of ArduPilot's time; every() is
        called about once a simulated second meanwhile (a command to repeat)."""
        start, last = self.t, -math.inf
        while not condition():
            if self.t - start > limit:
                raise AssertionError(f"ArduPilot did not {what} within {limit:g} s of its "
                                     f"time (t = {self.t:.1f} s)")
            if every is not None and self.t - last >= 1.0:
                last = self.t
                every()
            self.pump()

    def command(self, command, *params) -> None:
        params = list(params) + [0.0] * (7 - len(params))
        self.link.mav.command_long_send(1, 1, command, 0, *params)

    def streams(self) -> None:
        for message in (32, 30):
            self.command(self.mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message, 50_000)

    def position(self):
        return self.flight.local[-1][1:] if self.flight.local else (math.nan,) * 3

    def near(self, x, y, z, tolerance) -> bool:
        return math.dist(self.position(), (x, y, z)) < tolerance

    def go_to(self, x, y, z) -> None:
        # Position only (type_mask ignores velocity, acceleration and yaw).
        self.link.mav.set_position_target_local_ned_send(
            0, 1, 1, self.mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000,
            x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)

    def settle(self, seconds: float) -> None:
        """Lets `seconds` of ArduPilot's time pass with the last command standing."""
        until = self.t + seconds
        self.wait(lambda: self.t >= until, seconds + 5, "settle")

    def fly(self) -> Flight:
        m = self.mavutil.mavlink
        self.link.wait_heartbeat(timeout=60)
        # LOCAL_POSITION_NED (32) and ATTITUDE (30) 20 times a simulated second.
        self.wait(lambda: bool(self.flight.local) and not math.isnan(self.yaw), 120,
                  "send LOCAL_POSITION_NED and ATTITUDE", every=self.streams)
        self.wait(lambda: self.mode == GUIDED, 30, "enter GUIDED",
                  every=lambda: self.link.mav.set_mode_send(
                      1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED))
        # EKF3 wants about 20 s after the GPS fix before it lets the vehicle arm: retry.
        self.wait(lambda: self.armed, 120, "arm",
                  every=lambda: self.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1))
        self.mark("armed")
        self.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, TAKEOFF_ALT)
        self.wait(lambda: self.near(0, 0, -TAKEOFF_ALT, 0.3), 60, "reach 10 m")
        self.mark("at_altitude")
        hold_end = self.t + HOLD_SECONDS
        self.wait(lambda: self.t >= hold_end, HOLD_SECONDS + 5, "hold")
        self.mark("hold_end")
        self.go_to(NORTH, 0, -TAKEOFF_ALT)
        self.wait(lambda: self.near(NORTH, 0, -TAKEOFF_ALT, 0.5), 60, "reach 20 m north",
                  every=lambda: self.go_to(NORTH, 0, -TAKEOFF_ALT))
        self.settle(WAYPOINT_SETTLE)
        self.mark("north")
        self.go_to(0, 0, -TAKEOFF_ALT)
        self.wait(lambda: self.near(0, 0, -TAKEOFF_ALT, 0.5), 60, "come back",
                  every=lambda: self.go_to(0, 0, -TAKEOFF_ALT))
        self.settle(WAYPOINT_SETTLE)
        self.mark("back")
        # Yaw to face north (a quarter turn counter-clockwise from east), absolute: the spins
        # tested in the loop.
        self.command(m.MAV_CMD_CONDITION_YAW, YAW_DEG, 0, 1, 0)
        self.wait(lambda: abs(math.degrees(self.yaw) - YAW_DEG) < 2.0, 30, "yaw to north",
                  every=lambda: self.command(m.MAV_CMD_CONDITION_YAW, YAW_DEG, 0, 1, 0))
        self.settle(YAW_SETTLE)
        self.mark("yawed")
        self.wait(lambda: self.mode == LAND, 30, "enter LAND",
                  every=lambda: self.link.mav.set_mode_send(
                      1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LAND))
        self.wait(lambda: not self.armed, 90, "land and disarm")
        self.mark("disarmed")
        return self.flight


def _stop(process: subprocess.Popen, sig=signal.SIGTERM, grace: float = 10.0) -> None:
    if process.poll() is None:
        process.send_signal(sig)
        try:
            process.wait(grace)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def fly(binary: Path, workdir: Path, *, speedup: float = 10,
        bridge_args: tuple[str, ...] = (), mission: bool = True,
        sim_seconds: float | None = None) -> Flight:
    """Flies the mission (or, with mission=False, lets ArduPilot run sim_seconds of its
    time on the ground) against a fresh bridge; the bridge's CSV and frame log land in
    workdir. Any number of flights may run at once, from any number of test sessions: the
    bridge listens on a UDP port the kernel picks, and ArduPilot runs at an instance number
    claimed for the flight (quadfmu.sitl.instances), given the bridge's port."""
    from quadfmu.sitl.instances import claim_instance

    workdir.mkdir(parents=True, exist_ok=True)
    csv, frame_log = workdir / "flight.csv", workdir / "frames.bin"
    bridge_err = open(workdir / "bridge.err", "w")  # noqa: SIM115
    ardupilot_out = open(workdir / "ardupilot.out", "w")  # noqa: SIM115
    bridge = subprocess.Popen(
        [sys.executable, "-m", "quadfmu", "sitl", "--port", "0",
         "--output", str(csv), "--frame-log", str(frame_log), *bridge_args],
        stdout=subprocess.DEVNULL, stderr=bridge_err)
    ardupilot = None
    claim = None
    flight = Flight(csv=csv, frame_log=frame_log)
    try:
        line = _wait_for_line(workdir / "bridge.err", "listening on UDP", bridge, 120)
        port = int(re.search(r"listening on UDP [\d.]+:(\d+)", line).group(1))
        claim = claim_instance()
        ardupilot = subprocess.Popen(
            [str(binary), "--model", "JSON:127.0.0.1", "--speedup", f"{speedup:g}",
             "--defaults", ",".join(map(str, defaults(binary, workdir))),
             f"-I{claim.number}", "--sim-port-out", str(port),  # after -I, which moves it
             "--serial0", "tcp:0", "-w"],
            cwd=workdir, stdout=ardupilot_out, stderr=subprocess.STDOUT)
        link = f"tcp:127.0.0.1:{claim.mavlink_port}"
        if mission:
            with _connected(link, ardupilot) as m:
                flight = m.fly()
                flight.csv, flight.frame_log = csv, frame_log
        else:
            with _connected(link, ardupilot) as m:
                m.link.wait_heartbeat(timeout=60)
                m.wait(lambda: m.t >= sim_seconds, sim_seconds + 60, "run", every=m.streams)
                flight = m.flight
                flight.csv, flight.frame_log = csv, frame_log
    finally:
        if ardupilot is not None:
            flight.ardupilot_cpu = _cpu_seconds(ardupilot.pid)
            _stop(ardupilot)  # while the bridge still answers: SIGTERM works
        if claim is not None:
            claim.release()  # ArduPilot's ports are closed now
            flight.instance, flight.bridge_port = claim.number, port
        _stop(bridge, signal.SIGINT, grace=120)  # it writes the CSV on its way out
        bridge_err.close()
        ardupilot_out.close()
    flight.bridge_log = (workdir / "bridge.err").read_text()
    flight.ardupilot_log = (workdir / "ardupilot.out").read_text()
    return flight


def _cpu_seconds(pid: int) -> float:
    """user + system CPU time of a running process, s (Linux's /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@contextlib.contextmanager
def _connected(link: str, ardupilot: subprocess.Popen):
    # SITL opens its MAVLink port a moment after it starts: retry the connection.
    deadline = time.monotonic() + 60
    while True:
        try:
            mission = Mission(link)
            break
        except OSError:
            if ardupilot.poll() is not None or time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    try:
        yield mission
    finally:
        mission.link.close()


def _wait_for_line(path: Path, text: str, process: subprocess.Popen, limit: float) -> str:
    """The first line of the file that holds `text`, once the process wrote it."""
    deadline = time.monotonic() + limit
    while True:
        for line in path.read_text().splitlines():
            if text in line:
                return line
        if process.poll() is not None:
            raise AssertionError(f"the bridge exited: {path.read_text()}")
        if time.monotonic() > deadline:
            raise AssertionError(f"the bridge did not start within {limit:g} s")
        time.sleep(0.05)
