"""`quadfmu simulate`, and what it and `quadfmu system` do with a run."""

from __future__ import annotations

import time
from pathlib import Path

import quadfmu.cli.options as options
from quadfmu.cli.output import deliver
from quadfmu.errors import UsageError


def add_parser(sub, help: str):
    from quadfmu.model import paper  # numpy: only when the command is given, not for --help

    cases = "; ".join(f"{c}: " + " ".join(f"{n:g}" for n in rpm)
                      for c, rpm in paper.CASES.items())
    p = options.command_parser(
        sub, "simulate", help,
        description="Simulate the quadcopter and write the result as CSV (and the "
                    "metadata as CSV.json). Without --output, print the final state.\n"
                    f"Table 1 cases (n1 n2 n3 n4 in rpm): {cases}.",
        examples="  quadfmu simulate --case 2\n"
                 "  quadfmu simulate --case 3 --stop-time 5 --output run.csv\n"
                 "  quadfmu simulate --rpm 3760 3759 3760 3761 --param m=1.2 --formulation hybrid\n"
                 "  quadfmu simulate --rpm 1946 1946 1946 1946 --param-set os4 --plot plots/\n"
                 "  quadfmu simulate --input-file rpm.csv --hold --output run.csv\n"
                 "  quadfmu simulate --case 1 --initial Z=10 --initial psi=0.5 --output -\n"
                 "  quadfmu simulate --throttle 0.36 0.36 0.36 0.36 --param-set f450\n"
                 "\n"
                 "The input file is the CSV fmpy reads with `fmpy simulate --input-file`:\n"
                 '  "time","n1","n2","n3","n4"\n'
                 "  0,3760,3760,3760,3760\n"
                 "  1,3760,3759,3760,3761\n"
                 "read with linear interpolation (a repeated time is a step), or held "
                 "with --hold.\n",
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--case", type=int, choices=sorted(paper.CASES),
                        help="a case of the paper's Table 1")
    source.add_argument("--rpm", type=float, nargs=4, metavar=("N1", "N2", "N3", "N4"),
                        help="constant rotor speeds, rpm")
    source.add_argument("--input-file", type=Path, metavar="CSV",
                        help="rotor speeds over time, fmpy's input-file format")
    source.add_argument("--throttle", type=float, nargs=4, metavar=("T1", "T2", "T3", "T4"),
                        help="constant ESC throttles in [0, 1]: motors and battery "
                             "(input_mode 2), e.g. with --param-set f450")
    p.add_argument("--hold", action="store_true",
                   help="hold each row of --input-file until the next (default: linear)")
    p.add_argument("--stop-time", type=options.seconds, default=5.0, metavar="S",
                   help="end of the run, s (default 5)")
    p.add_argument("--step", type=options.seconds, default=0.01, metavar="H",
                   help="communication step, s (default 0.01)")
    p.add_argument("--param-set", metavar="NAME|TOML",
                   help="vehicle parameters: paper (default), os4, crazyflie2, f450 or a TOML file")
    p.add_argument("--param", type=options.name_value, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="override one parameter (repeatable), e.g. m=1.2, internal_step=1e-4")
    options.add_formulation_option(p)
    p.add_argument("--initial", type=options.name_value, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="initial pose or velocity (repeatable), e.g. Z=10, psi=0.5 (rad)")
    p.add_argument("--outputs", metavar="NAMES",
                   help="comma-separated outputs to record (default: all)")
    p.add_argument("--output", "-o", metavar="CSV",
                   help="write the result to this CSV ('-' for stdout)")
    p.add_argument("--plot", type=Path, metavar="DIR",
                   help="write position, attitude, controls and rotor-speed plots as PNG")
    p.add_argument("--rrd", type=Path, metavar="PATH",
                   help="write a rerun recording (needs the viewer extra)")
    options.add_fmu_option(p)
    options.add_quiet_option(p)
    p.set_defaults(run=_run_simulate)


def _run_simulate(args) -> int:
    from quadfmu.fmu.simulation import check, simulate
    from quadfmu.model import paper

    progress = options.progress_printer(args)
    if args.hold and args.input_file is None:
        raise UsageError("--hold applies to --input-file only")
    throttle = None
    if args.case is not None:
        rpm = paper.CASES[args.case]
    elif args.rpm is not None:
        rpm = tuple(args.rpm)
    elif args.throttle is not None:
        rpm, throttle = None, tuple(args.throttle)
    else:
        rpm = args.input_file
    outputs = None
    if args.outputs:
        outputs = [n.strip() for n in args.outputs.split(",") if n.strip()]
    run_options = dict(
        stop_time=args.stop_time, step=args.step, parameter_set=args.param_set,
        parameters=dict(args.param) or None, formulation=args.formulation,
        initial=dict(args.initial) or None, outputs=outputs,
        interpolation="hold" if args.hold else "linear", throttle=throttle,
    )
    # Check everything the API checks before the (possibly slow) build.
    check(rpm, **run_options)
    if args.output and args.output != "-":
        options.existing_parent("--output", Path(args.output))
    if args.rrd:
        options.existing_parent("--rrd", args.rrd)
        # before the run, not after
        options.import_viewer("quadfmu.viewer.rerun_export", needed_by="--rrd")
    fmu_path = options.ensure_fmu(args, progress)
    steps = args.stop_time / args.step
    if steps > 20_000:
        progress(f"simulating {steps:.0f} communication steps")
    started = time.perf_counter()
    result = simulate(rpm, fmu=fmu_path, **run_options)
    elapsed = time.perf_counter() - started

    deliver(result, args, progress, elapsed)
    return 0
