"""`quadfmu sweep`: the options and run of quadfmu.sweep (the sweep extra), with --rrd, which
draws the kept trajectories by the viewer. Nothing of quadfmu.sweep is imported until the
command is given; then a missing pandas, pyarrow or tqdm is said as the extra to install,
for `quadfmu sweep --help` too, rather than a parser without options."""

from __future__ import annotations

from pathlib import Path

from quadfmu import extras
from quadfmu.cli.options import Formatter, UsageError, import_viewer


def add_parser(sub, help: str):
    extras.require("sweep", *extras.MODULES["sweep"], needed_by="quadfmu sweep")
    from quadfmu.sweep import (
        SWEEP_DESCRIPTION,
        SWEEP_EPILOG,
        add_sweep_arguments,
        run_sweep_command,
    )

    p = sub.add_parser("sweep", help=help, formatter_class=Formatter,
                       description=SWEEP_DESCRIPTION, epilog=SWEEP_EPILOG)
    add_sweep_arguments(p)
    p.add_argument("--rrd", type=Path, metavar="PATH",
                   help="also write the kept trajectories (--trajectories) as a rerun "
                        "recording: a fan of trails coloured by the first varied input "
                        "(needs the viewer extra)")

    def run(args):
        if args.rrd is not None and not args.trajectories and args.spec is None:
            raise UsageError("--rrd draws the kept trajectories: add --trajectories")
        if args.rrd is not None:  # before the sweep flies, not after
            fans = import_viewer("quadfmu.viewer.sweep_view", needed_by="--rrd")
            module = import_viewer("quadfmu.viewer.rerun_export", needed_by="--rrd")
        code = run_sweep_command(args)
        if code == 0 and args.rrd is not None:
            args.rrd.parent.mkdir(parents=True, exist_ok=True)
            module.write_fan_rrd(fans.load_fan(args.out), args.rrd)
            print(f"wrote {args.rrd}")
        return code

    p.set_defaults(run=run)
    return p
