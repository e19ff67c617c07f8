"""What `quadfmu simulate` and `quadfmu system` do with a run: the CSV, the plots, the rerun
recording and the summary of the final state."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from quadfmu.cli.options import write_rrd

_SUMMARY = ("X", "Y", "Z", "phi", "theta", "psi", "U1", "U2", "U3", "U4")
# Added to the summary of a run in input_mode 2 (motors and battery).
_SUMMARY_MOTORS = ("n1_actual", "i1", "V_batt", "I_batt", "SoC", "P_batt")


def deliver(result, args, progress, elapsed: float) -> None:
    """What simulate and system do with a run: --output (CSV, or '-' for stdout), --plot
    (where the command has it), --rrd, and the summary unless the CSV went to stdout."""
    if args.output == "-":
        sys.stdout.write(_csv_text(result))
    elif args.output:
        out = Path(args.output)
        result.to_csv(out)
        progress(f"wrote {out} ({len(result)} rows) and {out.name}.json in {elapsed:.2f} s")
    if getattr(args, "plot", None):
        from quadfmu.report.plots import write_run_figures

        paths = write_run_figures(result, args.plot)
        progress(f"wrote {len(paths)} plots to {args.plot}")
    if args.rrd:
        write_rrd(result, args.rrd)
        progress(f"wrote {args.rrd}; open it with: rerun {args.rrd}")
    if args.output != "-":
        _print_summary(result)


def _csv_text(result) -> str:
    columns = ["time", *result.values]
    lines = [",".join(f'"{c}"' for c in columns)]
    rows = zip(result.time.tolist(), *(a.tolist() for a in result.values.values()),
               strict=True)
    lines += [",".join(map(repr, row)) for row in rows]
    return "\n".join(lines) + "\n"


def _print_summary(result) -> None:
    final = result.final()
    print(f"t = {final['time']:g} s ({len(result)} points, {result.settings['input']}, "
          f"formulation {result.settings['formulation']}, "
          f"parameter set {result.parameter_set or 'FMU defaults'})")
    motors = result.parameters.get("input_mode") == 2
    for name in (*_SUMMARY, *(_SUMMARY_MOTORS if motors else ())):
        if name not in final:
            continue
        value, unit = final[name], result.units.get(name, "")
        if name in ("phi", "theta", "psi"):
            value, unit = math.degrees(value), "deg"
        print(f"  {name:<6} {value: .6g} {unit}")
