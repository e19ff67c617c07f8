"""`quadfmu paper`: Table 1's four cases, the paper's Figures 5-14 and a report."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import quadfmu.cli.options as options
from quadfmu.errors import UsageError


def add_parser(sub, help: str):
    p = options.command_parser(
        sub, "paper", help,
        description="Run the four cases of Table 1 and write the paper's Figures 5 to 14 "
                    "(fig05_U1.png ... fig14_psi.png: one curve per case, solid, medium "
                    "dashed, short dashed, dash-dotted, each with its own markers so that "
                    "coinciding cases show; the paper's polynomial fit dotted), "
                    "figures.json, and report.md / report.html with simulated values "
                    "against the fits at t = 1..5 s.",
        examples="  quadfmu paper --out paper-out\n"
                 "  quadfmu paper --out /tmp/hybrid --formulation hybrid --check\n",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="directory to write into (created if missing)")
    p.add_argument("--param-set", metavar="NAME|TOML",
                   help="vehicle parameters (default: the paper set)")
    options.add_formulation_option(p)
    p.add_argument("--check", action="store_true",
                   help="exit with status 1 when a fit is missed inside its window")
    options.add_fmu_option(p)
    options.add_quiet_option(p)
    p.set_defaults(run=_run_paper)


def _run_paper(args) -> int:
    from quadfmu.model import parameters
    from quadfmu.report.report import write_report

    progress = options.progress_printer(args)
    started = time.perf_counter()
    if args.param_set is not None:
        parameters.load(args.param_set)  # a bad name fails before anything is written
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    fmu_path = options.ensure_fmu(args, progress)
    try:
        report = write_report(args.out, parameter_set=args.param_set,
                              formulation=args.formulation, fmu=fmu_path, progress=progress)
    except KeyboardInterrupt:
        # write_report works in a temporary folder that it removes: say so, not just
        # "interrupted", so that nobody looks for half a report.
        print(f"quadfmu: interrupted: nothing was written to {args.out} (the report is "
              "moved there only when complete)", file=sys.stderr)
        return 130
    held = [r for r in report.rows if r.in_window]
    passed = sum(bool(r.within_tolerance) for r in held)
    print(f"wrote {len(report.figures)} figures, {report.markdown.name} and "
          f"{report.html.name} to {report.directory} in {time.perf_counter() - started:.1f} s")
    print(f"{passed} of {len(held)} comparisons with the paper's fits within tolerance")
    if args.check and passed != len(held):
        print("quadfmu: error: some simulated values miss the paper's fits (see report.md)",
              file=sys.stderr)
        return options.EXIT_FAILED
    return 0
