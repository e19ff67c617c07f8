"""`quadfmu sitl`: the command line of the bridge (docs/sitl.md).

quadfmu.cli registers it as it does every command, by `add_parser(subparsers, help)`; this
module imports only argparse (and quadfmu.cli.options) until the command runs.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading
from pathlib import Path

EXAMPLES = """\
  quadfmu sitl                                   f450, motors and battery, UDP 127.0.0.1:9002
  quadfmu sitl --output flight.csv --rrd flight.rrd --view
  quadfmu sitl --wind 0 -2 0                     2 m/s wind from the east
  quadfmu sitl --param-set paper --max-rpm 7520  the paper's vehicle, PWM to rpm

then, in ArduCopter's folder (docs/sitl.md):
  arducopter --model JSON:127.0.0.1 --defaults copter.parm,$(quadfmu sitl --parm-path) -w
"""


def add_parser(sub, help: str) -> argparse.ArgumentParser:
    from quadfmu.cli.options import add_fmu_option, add_quiet_option, command_parser, name_value

    p = command_parser(
        sub, "sitl", help, examples=EXAMPLES,
        description="Serve the model to ArduPilot's SITL over its JSON interface: one servo "
                    "packet in, the model stepped by 1/frame_rate, one state out (lock-step; "
                    "ArduPilot's --speedup sets the pace). Ctrl-C stops it and writes the "
                    "recordings.")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, loopback only)")
    p.add_argument("--port", type=int, default=9002, help="UDP port (default 9002)")
    p.add_argument("--param-set", default="f450", metavar="NAME|TOML",
                   help="vehicle parameters (default f450: motors and battery, throttles "
                        "from PWM)")
    p.add_argument("--param", type=name_value, action="append", default=[],
                   metavar="NAME=VALUE", help="override one parameter (repeatable)")
    p.add_argument("--max-rpm", type=float, metavar="RPM",
                   help="drive rotor speeds instead of motors: n = throttle * RPM "
                        "(input_mode 1, e.g. the paper set)")
    p.add_argument("--wind", type=float, nargs=3, default=(0.0, 0.0, 0.0),
                   metavar=("VN", "VE", "VD"),
                   help="wind velocity in NED, m/s, the way the air moves (from the east: "
                        "0 -2 0)")
    p.add_argument("--outputs", metavar="NAMES",
                   help="comma-separated outputs to record (default: all)")
    p.add_argument("--output", "-o", metavar="CSV", type=Path,
                   help="write the flight to this CSV (and CSV.json), as simulate does")
    p.add_argument("--rrd", type=Path, metavar="PATH",
                   help="write a rerun recording (needs the viewer extra)")
    p.add_argument("--frame-log", type=Path, metavar="FILE",
                   help="write every packet and its reply (binary; for replays)")
    p.add_argument("--view", action="store_true",
                   help="show the flight live in the browser (needs the viewer extra)")
    p.add_argument("--view-port", type=int, default=8080, metavar="PORT",
                   help="the viewer's port (default 8080)")
    add_fmu_option(p)
    p.add_argument("--parm-path", action="store_true",
                   help="print the path of the shipped ArduPilot parameter file and exit")
    add_quiet_option(p)
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    if args.parm_path:
        from quadfmu.sitl import parm_path

        print(parm_path())
        return 0
    from quadfmu.cli.options import ensure_fmu, existing_parent, progress_printer, write_rrd
    from quadfmu.errors import FileWriteError, OptionError
    from quadfmu.sitl.bridge import Bridge
    from quadfmu.sitl.frames import ned_to_e
    from quadfmu.sitl.plant import Plant

    progress = progress_printer(args)
    if not 0 <= args.port <= 65535:
        raise OptionError(f"--port must be in [0, 65535], got {args.port}")
    for option, path in (("--output", args.output), ("--rrd", args.rrd),
                         ("--frame-log", args.frame_log)):
        if path is not None:
            existing_parent(option, path)
    record = None
    if args.outputs:
        from quadfmu.fmu.simulation import _output_names

        record = _output_names([n.strip() for n in args.outputs.split(",") if n.strip()])
    fmu_path = ensure_fmu(args, progress)
    plant = Plant(parameter_set=args.param_set, parameters=dict(args.param),
                  max_rpm=args.max_rpm, wind_E=ned_to_e(args.wind), fmu=fmu_path)
    view = None
    try:
        if args.view:
            view = _viewer().LiveView(plant.parameters, port=args.view_port)
        bridge = Bridge(plant, host=args.host, port=args.port, record=record,
                        frame_log=args.frame_log, view=view)
        host, port = bridge.address
        inputs = "throttles" if args.max_rpm is None else f"rpm = throttle * {args.max_rpm:g}"
        progress(f"listening on UDP {host}:{port} for ArduPilot's servo packets "
                 f"(parameter set {args.param_set}, {inputs}); Ctrl-C to stop")
        with _stop_on_sigterm(bridge):
            bridge.serve()  # until Ctrl-C or SIGTERM
    finally:
        if view is not None:
            view.close()
        plant.close()
    _summary(bridge, progress)
    if args.output is not None or args.rrd is not None:
        result = _result(bridge, args)
        if args.output is not None:
            result.to_csv(args.output)
            progress(f"wrote {args.output} ({len(result)} rows) and {args.output.name}.json")
        if args.rrd is not None:
            write_rrd(result, args.rrd)
            progress(f"wrote {args.rrd}")
    if bridge.frame_log_failed:
        import errno

        raise FileWriteError(args.frame_log, OSError(
            errno.EIO, "a write failed (a full disk?): the frame log is incomplete"))
    return 0


@contextlib.contextmanager
def _stop_on_sigterm(bridge):
    """SIGTERM ends the loop as Ctrl-C does, recordings written (in the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, lambda *_: bridge.stop())
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _viewer():
    from quadfmu.cli.options import import_viewer

    return import_viewer("quadfmu.viewer.sitl_view", needed_by="quadfmu sitl --view")


def _summary(bridge, progress) -> None:
    c = bridge.counters
    simulated = bridge.plant.time
    ratio = simulated / c.wall if c.wall > 0 else float("nan")
    progress(f"{c.frames} frames, {simulated:.2f} s simulated in {c.wall:.2f} s "
             f"({ratio:.2f}x real time; bridge CPU {c.cpu:.2f} s, "
             f"{c.cpu_per_frame() * 1e6:.1f} us a frame); {c.repeated} repeated, "
             f"{c.resets} resets, "
             f"{c.dropped} malformed packets dropped"
             + (f" (last: {c.last_drop})" if c.dropped else ""))


def _result(bridge, args):
    from quadfmu.fmu.result import Result

    plant = bridge.plant
    time_, values = bridge.recording()
    model = plant.stepper.model
    return Result(
        time_, values, units={n: model.units[n] for n in values},
        parameters=plant.parameters, parameter_set=args.param_set, fmu=model.identity,
        settings={"source": "quadfmu sitl (ArduPilot JSON SITL)",
                  "wind_NED": list(args.wind), "max_rpm": args.max_rpm,
                  "frames": bridge.counters.frames, "resets": bridge.counters.resets},
    )


if __name__ == "__main__":
    sys.exit(importlib.import_module("quadfmu.cli").main(["sitl", *sys.argv[1:]]))
