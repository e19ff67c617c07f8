"""`quadfmu view`: the viewer (the folder viewer/, installed as quadfmu.viewer; the viewer
extra), reached only through three names, imported when the command is given:
``quadfmu.viewer.cli.add_view_arguments(parser)`` defines its arguments,
``quadfmu.viewer.cli.run_view(args, result_loader)`` runs it (`result_loader` is `load_result`
below), and ``quadfmu.viewer.rerun_export.write_rrd(result, path)`` writes `--rrd`
(quadfmu.cli.options.write_rrd)."""

from __future__ import annotations

from quadfmu import extras
from quadfmu.cli.options import UsageError, command_parser, import_viewer


def add_parser(sub, help: str):
    description = "Show a run in the 3-D viewer (quadfmu.viewer, the `viewer` extra)."
    p = command_parser(
        sub, "view", help, description=description,
        examples="  quadfmu view --case 2                play case 2 of Table 1\n"
                 "  quadfmu view run.csv --speed 0.5     play a CSV of quadfmu simulate\n"
                 "  quadfmu view --live                  fly the FMU from the browser\n"
                 "  quadfmu view --case 4 --export run.html   a page that plays the run\n",
    )
    module = import_viewer("quadfmu.viewer.cli", needed_by="quadfmu view")
    add_arguments = getattr(module, "add_view_arguments", None)
    run_view = getattr(module, "run_view", None)
    if add_arguments is None or run_view is None:
        raise extras.missing(
            "viewer", "quadfmu.viewer.cli lacks add_view_arguments(parser) or "
            "run_view(args, result_loader)", needed_by="quadfmu view")
    add_arguments(p)

    def run(args):
        # The viewer's modules import viser and rerun when they run, not with its cli.
        extras.require("viewer", *extras.MODULES["viewer"], needed_by="quadfmu view")
        return run_view(args, load_result) or 0

    p.set_defaults(run=run)
    return p


def load_result(source=None, /, **options):
    """The result loader handed to the viewer. ``load_result(2)``: Table 1's case 2,
    simulated; ``load_result("run.csv")``: a result read back with its metadata (see
    quadfmu.read_csv); ``load_result(rpm=..., stop_time=...)``: any run of quadfmu.simulate
    (``case=N`` also works there)."""
    if isinstance(source, int) and not isinstance(source, bool):
        options["case"] = source
    elif source is not None:
        from quadfmu.fmu.result import read_csv

        return read_csv(source)
    from quadfmu.fmu.simulation import simulate

    case = options.pop("case", None)
    if case is not None:
        options["rpm"] = _case_rpm(case)
    rpm = options.pop("rpm", None)
    return simulate(rpm, **options)


def _case_rpm(case) -> tuple[float, ...]:
    from quadfmu.model import paper

    try:
        return paper.CASES[int(case)]
    except (KeyError, TypeError, ValueError):
        raise UsageError(f"case must be one of {', '.join(map(str, paper.CASES))}, "
                         f"not {case!r}") from None

