"""`quadfmu sitl` against ArduCopter: the speed reached and where the time goes.

    ARDUPILOT_SITL=../shared/ardupilot python benchmarks/sitl.py              # --speedup 10
    ARDUPILOT_SITL=../shared/ardupilot python benchmarks/sitl.py --speedup 20
    python benchmarks/sitl.py --replay FRAMES.bin    # the bridge alone on a recorded flight
    python benchmarks/sitl.py --stepping             # Plant.step against Stepper.do_step

The first flies the mission of tests/sitl/test_sitl_ardupilot.py once and prints the simulated
time, the wall clock, and the CPU time of ArduPilot, of the bridge and of the FMU's steps
inside it (lock-step: a frame costs their sum). The second replays a frame log (written by
`quadfmu sitl --frame-log`) into a bridge with no ArduPilot and no socket, and times the
bridge's own work per frame and the FMU's step beside it.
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
    print(flight.bridge_log.strip().splitlines()[1])
    print(f"ArduPilot CPU {flight.ardupilot_cpu:.2f} s; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def replay(path: Path) -> None:
    from quadfmu.sitl.bridge import Bridge, read_frame_log
    from quadfmu.sitl.plant import Plant

    pairs = read_frame_log(path)
    plant = Plant()
    bridge = Bridge(plant, port=0, record=("X", "Y", "Z"))
    started = time.thread_time()
    for packet, _ in pairs:
        bridge.handle(packet)
    cpu = time.thread_time() - started
    c = bridge.counters
    model = c.seconds["model"] * c.frames / max(c.model_samples, 1)
    print(f"{c.frames} frames: {cpu / c.frames * 1e6:.1f} us of CPU a frame, of which the "
          f"FMU's step {model / c.frames * 1e6:.1f} us; load average {os.getloadavg()[0]:.1f}")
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
