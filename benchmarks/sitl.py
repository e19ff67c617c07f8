"""`quadfmu sitl` against ArduCopter: the speed reached and where the time goes.

    ARDUPILOT_SITL=../shared/ardupilot python benchmarks/sitl.py              # --speedup 10
    ARDUPILOT_SITL=../shared/ardupilot python benchmarks/sitl.py --speedup 20
    python benchmarks/sitl.py --replay FRAMES.bin    # the bridge alone on a recorded flight
    python benchmarks/sitl.py --stepping             # Plant.step against Stepper.do_step

The first flies the mission of tests/sitl/test_sitl_ardupilot.py once and prints the simulated
time, the wall clock, and the CPU time of ArduPilot and of the bridge (lock-step: a frame
costs their sum). The second replays a frame log (written by `quadfmu sitl --frame-log`)
and times the parts of the bridge's frame apart (replay's docstring).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "support")]

import sitl_flight  # noqa: E402


def fly(speedup: float) -> None:
    binary = sitl_flight.arducopter()
    if binary is None:
        sys.exit(sitl_flight.SKIP_REASON)
    with tempfile.TemporaryDirectory() as scratch:
        flight = sitl_flight.fly(binary, Path(scratch) / "flight", speedup=speedup,
                                 bridge_args=("--outputs", "X,Y,Z"))
    summary = next(line for line in flight.bridge_log.splitlines() if " frames, " in line)
    frames = int(summary.split()[1])
    print(summary)
    print(f"ArduPilot CPU {flight.ardupilot_cpu:.2f} s, "
          f"{flight.ardupilot_cpu / frames * 1e6:.1f} us a frame; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def replay(path: Path) -> None:
    """The bridge's budget a frame on a recorded flight, each part timed over every frame by
    the CPU clock: Bridge.handle (what a test or a replay calls: a copy, the C frame, the
    reply as bytes), the C frame alone (parse, step, record, reply), the FMU's step alone
    (SetReal, DoStep, GetReal from C), an empty call into the library (ctypes' own cost),
    and one UDP datagram each way between two sockets of this process (both sides: a
    frame's sockets cost the bridge about half of it)."""
    import socket

    from quadfmu.sitl.bridge import Bridge, read_frame_log
    from quadfmu.sitl.plant import Plant

    packets = [packet for packet, _ in read_frame_log(path)]
    plant = Plant()
    bridge = Bridge(plant, port=0, record=("X", "Y", "Z"))
    lib, handle, at, buffer = plant.lib, plant.frame, bridge._packet_at, bridge._packet
    n = len(packets)

    def restart():
        plant.reset()
        lib.quad_sitl_restart(handle)

    def c_frames():
        for packet in packets:
            buffer[:len(packet)] = packet
            lib.quad_sitl_frame(handle, at, len(packet))

    def steps():
        for _ in packets:
            lib.quad_sitl_step(handle, 1.0 / 1200)

    def empty_calls():
        for _ in packets:
            lib.quad_sitl_reply(handle)

    a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (a, b):
        s.bind(("127.0.0.1", 0))
    reply, there, space = bridge.handle(packets[0]), b.getsockname(), bytearray(4096)
    restart()

    def udp():
        for packet in packets:
            a.sendto(packet, there)
            _, source = b.recvfrom_into(space)
            b.sendto(reply, source)
            a.recv_into(space)

    parts = {"Bridge.handle": lambda: [bridge.handle(p) for p in packets],
             "quad_sitl_frame": c_frames, "FMU step (quad_sitl_step)": steps,
             "empty library call": empty_calls, "UDP both ways, both sides": udp}
    for name, run in parts.items():
        restart()
        started = time.thread_time()
        run()
        print(f"{name:28s} {(time.thread_time() - started) / n * 1e6:6.1f} us a frame")
    print(f"{n} frames of {path}; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores")
    for s in (a, b):
        s.close()
    bridge.close()
    plant.close()


def stepping(steps: int = 3000) -> None:
    """The f450 at 1200 Hz, throttles held: the bridge's raw calls against Stepper's."""
    from quadfmu.sitl.plant import Plant

    plant = Plant(parameters={"ground": 0})
    h = 1.0 / 1200
    started = time.perf_counter()
    for _ in range(steps):
        plant.step((0.36, 0.36, 0.36, 0.36), h)
    raw = (time.perf_counter() - started) / steps
    plant.reset()  # the Stepper's own clock back at 0 with the FMU's
    stepper = plant.stepper
    started = time.perf_counter()
    for _ in range(steps):
        stepper.do_step((0.36, 0.36, 0.36, 0.36))
    checked = (time.perf_counter() - started) / steps
    print(f"a 1/1200 s step: Plant.step {raw * 1e6:.1f} us, Stepper.do_step {checked * 1e6:.1f}"
          f" us ({checked / raw:.1f}x); load average {os.getloadavg()[0]:.1f}")
    plant.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--replay", type=Path, metavar="FRAMES")
    parser.add_argument("--stepping", action="store_true")
    args = parser.parse_args()
    if args.stepping:
        stepping()
    elif args.replay is not None:
        replay(args.replay)
    else:
        fly(args.speedup)


if __name__ == "__main__":
    main()
