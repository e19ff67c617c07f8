"""`quadfmu system`: an SSP system run by libcosim."""

from __future__ import annotations

import time
from pathlib import Path

import quadfmu.cli.options as options
from quadfmu.cli.output import deliver
from quadfmu.errors import UsageError


def add_parser(sub, help: str):
    p = options.command_parser(
        sub, "system", help,
        description="Run an SSP 1.0 system of co-simulation FMUs, such as dist/QuadHover.ssp "
                    "(the quadcopter flown by QuadController.fmu), with libcosim's fixed-step "
                    "algorithm, and write the quadcopter's run as CSV (and CSV.json) like "
                    "'quadfmu simulate': 'quadfmu view' plays it.",
        examples="  quadfmu system dist/QuadHover.ssp --stop-time 10 --output run.csv\n"
                 "  quadfmu system dist/QuadHover.ssp --set controller.X_ref=1 --rrd run.rrd\n",
    )
    p.add_argument("ssp", type=Path, metavar="FILE.ssp", help="the SSP archive")
    p.add_argument("--stop-time", type=options.seconds, default=10.0, metavar="S",
                   help="end of the run, s (default 10)")
    p.add_argument("--step", type=options.seconds, default=0.01, metavar="H",
                   help="communication step, s (default 0.01)")
    p.add_argument("--set", type=options.name_value, action="append", default=[],
                   metavar="COMPONENT.NAME=VALUE",
                   help="a start value of a component's variable (repeatable), on top of the "
                        "SSD's parameter bindings, e.g. controller.Z_ref=2")
    p.add_argument("--output", "-o", metavar="CSV",
                   help="write the result to this CSV ('-' for stdout)")
    p.add_argument("--rrd", type=Path, metavar="PATH",
                   help="write a rerun recording (needs the viewer extra)")
    options.add_quiet_option(p)
    p.set_defaults(run=_run_system)


def _run_system(args) -> int:
    from quadfmu.fmu import system

    progress = options.progress_printer(args)
    start_values: dict[str, dict[str, float]] = {}
    for name, value in args.set:
        component, dot, variable = name.partition(".")
        if not dot or not component or not variable:
            raise UsageError(f"--set {name}={value:g}: expected COMPONENT.NAME=VALUE")
        start_values.setdefault(component, {})[variable] = value
    if args.output and args.output != "-":
        options.existing_parent("--output", Path(args.output))
    if args.rrd:
        options.existing_parent("--rrd", args.rrd)
        # before the run, not after
        options.import_viewer("quadfmu.viewer.rerun_export", needed_by="--rrd")
    started = time.perf_counter()
    result = system.run(args.ssp, stop_time=args.stop_time, step=args.step,
                        start_values=start_values, record=gnc_record(args.ssp))
    elapsed = time.perf_counter() - started
    deliver(result, args, progress, elapsed)
    return 0


# What a run of QuadGNC.ssp records beside the plant's outputs, as columns "estimator.X",
# "sensors.imu_ax", ...: the estimated pose (`quadfmu view` draws a ghost vehicle there) and
# the raw IMU (plotted against the truth's ax_B ay_B az_B and p q r).
ESTIMATED_POSE = ("X", "Y", "Z", "phi", "theta", "psi", "qw", "qx", "qy", "qz")
RAW_IMU = ("imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz")


def gnc_record(ssp: Path) -> dict[str, tuple[str, ...]]:
    """system.run's record of the estimator's ESTIMATED_POSE and the sensors' RAW_IMU, for
    the components the SSP has (QuadGNC.ssp's; none of QuadHover.ssp)."""
    from quadfmu.fmu import system

    components, _, _ = system.structure(system.check_ssp(ssp))
    wanted = {system.ESTIMATOR: ESTIMATED_POSE, system.SENSORS: RAW_IMU}
    return {c: names for c, names in wanted.items() if c in components}
