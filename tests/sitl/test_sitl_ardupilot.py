"""The real ArduCopter flies `quadfmu sitl` (issue 26): GUIDED, arm, take off to 10 m, hold
30 s, 20 m north and back, yaw to north, land, disarm; once calm and once in a 2 m/s wind
from the east, both flown at --speedup 10 at the same time, then a few seconds at --speedup 1.
Every property below is read from those three runs. Each ArduPilot runs at an instance
number claimed for it and each bridge on a port the kernel picks (sitl_flight.fly), so other
sessions' flights may run beside these.

Needs ARDUPILOT_SITL (the arducopter binary or its folder; .ci/run sets it to
../shared/ardupilot when that exists) and pymavlink (the dev extra); skips otherwise.
"""

from __future__ import annotations

import math
import os
import re
import resource
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import sitl_flight
from sitl_flight import HOLD_SECONDS, NORTH, TAKEOFF_ALT, YAW_DEG

BINARY = sitl_flight.arducopter()
pytestmark = pytest.mark.skipif(BINARY is None, reason=sitl_flight.SKIP_REASON)

RECORDED = ("--outputs", "X,Y,Z,qw,qx,qy,qz")
WIND = ("--wind", "0", "-2", "0")  # NED, m/s: the air moves west, the wind is from the east
SLOW_SECONDS = 4.0  # s of ArduPilot's time at --speedup 1


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    pytest.importorskip("pymavlink")
    root = tmp_path_factory.mktemp("sitl")
    before = _cpu_use()
    with ThreadPoolExecutor(2) as pool:
        calm = pool.submit(sitl_flight.fly, BINARY, root / "calm", speedup=10,
                           bridge_args=RECORDED)
        windy = pool.submit(sitl_flight.fly, BINARY, root / "windy", speedup=10,
                            bridge_args=(*RECORDED, *WIND))
        flown = {"calm": calm.result(), "windy": windy.result()}
    flown["load"] = os.getloadavg()[0]  # over the last minute of the two flights
    flown["others"] = _others_cores(before, _cpu_use())
    flown["slow"] = sitl_flight.fly(BINARY, root / "slow", speedup=1, mission=False,
                                    sim_seconds=SLOW_SECONDS, bridge_args=RECORDED)
    return flown


def _cpu_use() -> tuple[float, float, float]:
    """(wall clock, CPU seconds the machine's cores were busy or taken by the hypervisor
    (/proc/stat; 0 elsewhere), CPU seconds of this process and its reaped children)."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        busy = (sum(fields[:8]) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        busy = 0.0
    own = [resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    return time.monotonic(), busy, sum(r.ru_utime + r.ru_stime for r in own)


def _others_cores(before, after) -> float:
    """The cores other processes kept busy between two _cpu_use, on average: the machine's
    busy time less the flights' own (this process, the bridges and ArduPilot, which are its
    children and reaped by then)."""
    wall, busy, own = (b - a for a, b in zip(before, after, strict=True))
    return max(busy - own, 0.0) / wall if busy > 0.0 else 0.0


class Track:
    """A flight's truth (the bridge's recording, NED) beside ArduPilot's estimate."""

    def __init__(self, flight) -> None:
        from quadfmu.fmu.result import read_csv

        r = read_csv(flight.csv)
        self.flight = flight
        self.time = r.time
        # E is east-north-up (docs/conventions.md): north is Y, east X, down -Z
        self.ned = np.column_stack([r["Y"], r["X"], -r["Z"]])
        # The model's heading psi (counter-clockwise from east) as ArduPilot's yaw
        # (clockwise from north), by the paper's quaternion rather than the bridge's map
        w, x, y, z = (r[n] for n in ("qw", "qx", "qy", "qz"))
        psi = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        self.yaw = (90.0 - psi + 180.0) % 360.0 - 180.0
        local = np.array(flight.local)
        self.ekf_time, self.ekf = local[:, 0], local[:, 1:]

    def between(self, start: str, end: str) -> np.ndarray:
        marks = self.flight.marks
        inside = (self.time >= marks[start]) & (self.time <= marks[end])
        return self.ned[inside]

    def at(self, mark: str) -> int:
        return int(np.searchsorted(self.time, self.flight.marks[mark]))

    def touchdown(self) -> float:
        """When the vehicle is back on the ground (Z = 0) after the flight, s."""
        after = self.time > self.flight.marks["yawed"]
        return float(self.time[after][np.argmax(self.ned[after, 2] >= 0.0)])

    def ekf_error(self) -> np.ndarray:
        """|EKF - truth| at each LOCAL_POSITION_NED from arming to touchdown, m. ArduPilot's
        time_boot_ms is the bridge's timestamp (SITL's clock runs on it from 0). Touchdown
        ends it: the FMU's ground stops the vehicle within one sub-step, a deceleration no
        accelerometer reading carries, and the EKF then runs on below the ground for a
        while (docs/sitl.md)."""
        chosen = (self.ekf_time >= self.flight.marks["armed"]) & \
            (self.ekf_time <= self.touchdown())
        truth = np.column_stack([np.interp(self.ekf_time[chosen], self.time, self.ned[:, k])
                                 for k in range(3)])
        return np.linalg.norm(truth - self.ekf[chosen], axis=1)


@pytest.fixture(scope="module")
def calm(flights):
    return Track(flights["calm"])


@pytest.fixture(scope="module")
def windy(flights):
    return Track(flights["windy"])


HOVER = np.array([0.0, 0.0, -TAKEOFF_ALT])


def test_takes_off_to_10_m_and_holds_within_half_a_metre_for_30_s(calm):
    marks = calm.flight.marks
    # 1e-6 s: the marks are ArduPilot's millisecond times as doubles, and 80.475 - 50.475
    # rounds to 29.999999999999993
    assert marks["hold_end"] - marks["at_altitude"] >= HOLD_SECONDS - 1e-6
    held = calm.between("at_altitude", "hold_end")
    error = np.linalg.norm(held - HOVER, axis=1)
    assert error.max() < 0.5, f"worst {error.max():.3f} m off the hover point"


def test_flies_20_m_north_and_back(calm):
    north = calm.between("hold_end", "north")
    closest = np.linalg.norm(north - [NORTH, 0.0, -TAKEOFF_ALT], axis=1).min()
    assert closest < 0.5, f"closest approach to 20 m north: {closest:.3f} m"
    back = calm.ned[calm.at("back")]
    assert np.linalg.norm(back - HOVER) < 1.0  # ArduPilot said 0.5 m; + its EKF's 1 m


def test_a_yaw_command_turns_the_model_the_way_ardupilot_means(calm):
    # North, ArduPilot's 0 degrees, is the model's psi = +90 degrees: a turn to the left.
    yaw = calm.yaw[calm.at("yawed")]
    assert abs(yaw - YAW_DEG) < 3.0, f"the model's heading is {yaw:.1f} degrees"


def test_lands_and_disarms(calm):
    final = calm.ned[-1]
    assert final[2] == 0.0  # on the ground (the FMU's contact holds it at Z = 0)
    assert np.linalg.norm(final[:2]) < 1.0  # where it took off


def test_ekf_agrees_with_the_truth_within_a_metre_throughout(calm, windy):
    for track in (calm, windy):
        error = track.ekf_error()
        assert len(error) > 50 * 20  # LOCAL_POSITION_NED at 20 Hz over 50 s or more
        assert error.max() < 1.0, f"worst EKF error {error.max():.3f} m"


def test_holds_within_a_metre_in_a_2_m_s_wind_from_the_east(windy):
    held = windy.between("at_altitude", "hold_end")
    error = np.linalg.norm(held - HOVER, axis=1)
    assert error.max() < 1.0, f"worst {error.max():.3f} m off the hover point in the wind"
    assert "north" in windy.flight.marks and "disarmed" in windy.flight.marks


RATE = 1200  # Hz: ArduCopter's SIM_RATE_HZ, the frames a simulated second
# The speed: 5x real time, a frame every 1 / (5 * RATE) s = 167 us of wall clock.
SPEEDUP = 5.0
# The share of that frame the bridge (its loop: sockets, the C frame, the FMU's step) may
# use, by its own CPU clock: half, the whole frame at 10x. In lock-step ArduPilot and the
# bridge take turns, so if the flight misses 5x with the bridge under half, ArduPilot used
# the other half or more: the bridge is not what holds it back. Measured 37 us a frame at
# a load of 9.6 on 2 cores (docs/sitl.md), where the Python loop used 138 us; other
# processes stretch every CPU time (each frame starts with caches they emptied), which the
# factor 2 leaves room for.
BRIDGE_SHARE = 0.5


def _speed(flight) -> tuple[float, float, float]:
    """Simulated seconds, the bridge's CPU seconds per frame (its summary) and ArduPilot's
    (/proc), for a flight."""
    line = flight.bridge_log
    frames = int(re.search(r"(\d+) frames, ", line).group(1))
    simulated = float(re.search(r"([\d.]+) s simulated", line).group(1))
    bridge = float(re.search(r"bridge CPU ([\d.]+) s", line).group(1))
    return simulated, bridge / frames, flight.ardupilot_cpu / frames


def test_the_bridge_leaves_ardupilot_the_time_for_5_times_real_time(flights):
    # Holds on a busy machine too: the bridge's own CPU time per frame against the frame
    # period at 5x, whatever else runs (which lengthens the wall clock, not this).
    period = 1.0 / (SPEEDUP * RATE)
    for name in ("calm", "windy"):
        _, bridge, ardupilot = _speed(flights[name])
        assert ardupilot > 0.0 and bridge > 0.0
        assert bridge < BRIDGE_SHARE * period, (
            f"{name}: the bridge used {bridge * 1e6:.1f} us of CPU a frame, more than "
            f"{BRIDGE_SHARE:.0%} of the {period * 1e6:.0f} us a frame has at {SPEEDUP:g}x "
            f"(ArduPilot {ardupilot * 1e6:.1f} us; load {flights['load']:.1f})")


def test_speedup_10_runs_at_least_5_times_faster_than_real_time(flights):
    # In lock-step ArduPilot and the bridge take turns: a frame costs the sum of their CPU
    # times, which is what a machine with a core for each flight runs at. The two flights
    # fly at once, each pair keeping about one process running: they had a core each where
    # other processes kept less than a quarter of a core busy meanwhile (measured from
    # /proc/stat; the load average, a minute's mean, missed a suite's worker starting
    # mid-flight: 4.98x by the wall clock at a load of 2.0). Beyond that the other
    # processes take the cores (the wall clock) and empty the caches (the CPU times too),
    # and the test above is the one that holds: the bridge is not what holds the flight back.
    # With a core for each flight the wall clock is asserted too: the bridge's own count of
    # simulated seconds over its wall-clock seconds (measured 8.6x and 9.0x, two flights at
    # once at a load of 1.7 on the 2-core EPYC, docs/sitl.md).
    ratios, walls = {}, {}
    for name in ("calm", "windy"):
        _, bridge, ardupilot = _speed(flights[name])
        ratios[name] = 1.0 / (RATE * (bridge + ardupilot))
        walls[name] = float(re.search(r"\(([\d.]+)x real time", flights[name].bridge_log)
                            .group(1))
    load, others, cores = flights["load"], flights["others"], os.cpu_count() or 1
    if load > max(cores, 2) or others >= 0.25:
        pytest.skip(f"load average {load:.1f} on {cores} cores, {others:.2f} of a core busy "
                    "with other processes during the flights: CPU-time speed "
                    + ", ".join(f"{n} {r:.2f}x" for n, r in ratios.items())
                    + ", wall clock " + ", ".join(f"{n} {r:.2f}x" for n, r in walls.items())
                    + "; the 5x of issue 26 is for a machine with a core to spare")
    for name, ratio in ratios.items():
        assert ratio >= SPEEDUP, f"{name}: {ratio:.2f}x real time from the CPU times"
        assert walls[name] >= SPEEDUP, (
            f"{name}: {walls[name]:.2f}x real time by the wall clock (load {load:.1f}, "
            f"{others:.2f} of a core busy with other processes)")


def test_same_frames_in_give_the_same_states_out(flights):
    """The whole calm flight's frames, replayed into a fresh bridge with no ArduPilot and no
    pacing, give its replies byte for byte; and at --speedup 1 ArduPilot sent the same
    frames as at 10 and got the same states for as long as it ran."""
    from quadfmu.sitl.bridge import Bridge, read_frame_log
    from quadfmu.sitl.plant import Plant

    flown = read_frame_log(flights["calm"].frame_log)
    plant = Plant()
    try:
        bridge = Bridge(plant, port=0)
        for k, (packet, reply) in enumerate(flown):
            assert bridge.handle(packet) == reply, f"frame {k} answered differently"
        bridge.close()
    finally:
        plant.close()
    slow = read_frame_log(flights["slow"].frame_log)
    assert len(slow) >= SLOW_SECONDS * 1200  # 1200 frames a simulated second
    assert slow == flown[:len(slow)]


def test_speedup_1_runs_at_real_time(flights):
    slow = flights["slow"].bridge_log
    ratio = float(re.search(r"\(([\d.]+)x real time", slow).group(1))
    # ArduPilot paces itself to the wall clock at --speedup 1: never much faster (a
    # machine can only make it slower). 1.5: the first frames come in a burst at start-up.
    assert ratio <= 1.5
    assert math.isfinite(ratio)
