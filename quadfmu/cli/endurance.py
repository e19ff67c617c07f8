"""`quadfmu endurance`: hover endurance with motors and battery."""

from __future__ import annotations

import quadfmu.cli.options as options


def add_parser(sub, help: str):
    p = options.command_parser(
        sub, "endurance", help,
        description="Hover the vehicle in input_mode 2 (motors and battery) until its pack "
                    "is empty: every communication step the four throttles come from the "
                    "inverse motor model for the hover speed at the measured pack voltage. "
                    "Prints the hover current and power and the times to 80 % drawn (the "
                    "usual landing point) and to empty. docs/motors-and-battery.md compares "
                    "them with published figures.",
        examples="  quadfmu endurance --param-set f450\n"
                 "  quadfmu endurance --param-set f450 --step 0.5\n"
                 "  quadfmu endurance --param m=1.2 --param capacity=3000\n",
    )
    p.add_argument("--param-set", metavar="NAME|TOML", default="f450",
                   help="a parameter set with motors and battery (default f450)")
    p.add_argument("--param", type=options.name_value, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="override one parameter of the set (repeatable), e.g. m=1.2, "
                        "capacity=3000 (mAh)")
    p.add_argument("--step", type=options.seconds, default=0.1, metavar="H",
                   help="communication step, s (default 0.1)")
    options.add_fmu_option(p)
    options.add_quiet_option(p)
    p.set_defaults(run=_run_endurance)


def _run_endurance(args) -> int:
    from quadfmu.fmu.endurance import endurance
    from quadfmu.model import parameters

    parameters.load(args.param_set)  # a wrong name fails before the build
    fmu_path = options.ensure_fmu(args, options.progress_printer(args))
    print(endurance(args.param_set, parameters=dict(args.param) or None, step=args.step,
                    fmu=fmu_path).summary())
    return 0
