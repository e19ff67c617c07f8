"""`quadfmu fmu-path`: where an FMU is, for fmpy and tools outside Python."""

from __future__ import annotations

from quadfmu.cli.options import add_quiet_option, command_parser, progress_printer


def add_parser(sub, help: str):
    p = command_parser(
        sub, "fmu-path", help,
        description="Print the path of an FMU: the one installed with quadfmu, or in a "
                    "source checkout dist/'s, built first if it is missing or stale. Only "
                    "the path goes to stdout, so that other tools can take it.",
        examples='  fmpy simulate "$(quadfmu fmu-path)" --start-values n2 3759 n4 3761\n'
                 "  quadfmu fmu-path --fmi 3\n"
                 "  quadfmu fmu-path --name QuadController\n",
    )
    p.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="the FMI version (default 2)")
    p.add_argument("--name", default="Quadcopter",
                   help="the model: Quadcopter (default), QuadController, QuadClosedLoop, "
                        "QuadSensors, QuadEstimator")
    add_quiet_option(p)
    p.set_defaults(run=_run_fmu_path)


def _run_fmu_path(args) -> int:
    from quadfmu import fmu

    print(fmu.fmu_path(args.name, f"{args.fmi}.0", progress=progress_printer(args)))
    return 0
