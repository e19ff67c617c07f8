"""The `quadfmu` command (also `python -m quadfmu`).

    quadfmu build                         build dist/Quadcopter.fmu
    quadfmu build --out DIR               every FMU into DIR
    quadfmu fmu-path                      where the FMU is: fmpy simulate "$(quadfmu fmu-path)"
    quadfmu simulate --case 2 --output run.csv
    quadfmu paper --out paper-out         Table 1's cases, Figures 5-14, report.md/.html
    quadfmu info                          the FMU's variables, units, parameters
    quadfmu view ...                      the viewer (the `viewer` extra)

Bad input ends in one line on stderr, ``quadfmu: error: ...``, and exit status 2; a run
that fails (the FMU refuses, the build fails, a file cannot be written) exits with 1.
Progress goes to stderr, results to stdout or files.

The viewer is another package (viewer/), reached only through three names, imported when
used: ``viewer.cli.add_view_arguments(parser)`` defines the arguments of `quadfmu view`,
``viewer.cli.run_view(args, result_loader)`` runs it, and ``viewer.rerun_export.write_rrd
(result, path)`` writes `simulate --rrd`. `result_loader` is `load_result` below.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

# Only light modules here: `quadfmu --help` and `--version` import nothing more (no numpy,
# scipy, matplotlib or fmpy; tests/test_cli_first_steps.py checks). A command imports what
# it needs when it runs, and the parsers of simulate, sweep and view, which need numpy,
# pandas or the viewer to be defined, are filled in only when that command is given.
import quadfmu
from quadfmu import extras
from quadfmu.errors import QuadFMUError
from quadfmu.files import FileWriteError, make_directory
from quadfmu.fmu import FMUBuildError

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1

class UsageError(QuadFMUError, ValueError):
    """Command-line arguments argparse (or a check of ours) rejects."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: no usage dump, a pointer to --help instead; and no
    prefix matching (allow_abbrev=False), so that a short option such as `--param` is
    never read as a longer one (`--param-set`) a command happens to have."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        raise UsageError(f"{message} (see '{self.prog} --help')")


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def _progress(args):
    """A function printing `quadfmu: <message>` to stderr, or doing nothing with --quiet."""
    if getattr(args, "quiet", False):
        return lambda message: None
    return lambda message: print(f"quadfmu: {message}", file=sys.stderr, flush=True)


# ---- shared argument parsing --------------------------------------------------------------


def _name_value(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name.strip()}={value!r}: not a number") from None
    return name.strip(), number


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number of seconds")
    return value


def _existing_parent(option: str, path: Path) -> Path:
    """path, if its directory exists: a typo in a file name must not make folders (as cp
    and fmpy refuse too). Options that name a directory to write into create it."""
    parent = path.parent
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise UsageError(f"{option} {path}: the directory {parent} {what}")
    return path


def _ensure_fmu(args, progress):
    """The FMU to run: --fmu as given, else dist/Quadcopter.fmu, built first if stale."""
    from quadfmu import fmu

    return fmu.ensure_fmu(getattr(args, "fmu", None), progress=progress)


def load_result(source=None, /, **options):
    """The result loader handed to the viewer. ``load_result(2)``: Table 1's case 2,
    simulated; ``load_result("run.csv")``: a result read back with its metadata (see
    quadfmu.read_csv); ``load_result(rpm=..., stop_time=...)``: any run of quadfmu.simulate
    (``case=N`` also works there)."""
    if isinstance(source, int) and not isinstance(source, bool):
        options["case"] = source
    elif source is not None:
        from quadfmu.result import read_csv

        return read_csv(source)
    from quadfmu.simulation import simulate

    case = options.pop("case", None)
    if case is not None:
        options["rpm"] = _case_rpm(case)
    rpm = options.pop("rpm", None)
    return simulate(rpm, **options)


def _case_rpm(case) -> tuple[float, ...]:
    from quadfmu import paper

    try:
        return paper.CASES[int(case)]
    except (KeyError, TypeError, ValueError):
        raise UsageError(f"case must be one of {', '.join(map(str, paper.CASES))}, "
                         f"not {case!r}") from None


# ---- build --------------------------------------------------------------------------------


def _add_build(sub):
    p = sub.add_parser(
        "build", help="build the FMUs from fmu_src/, or write them to a folder",
        formatter_class=_Formatter,
        description="Build the Quadcopter FMI 2.0 FMU from fmu_src/ (python build_fmu.py "
                    "builds everything). --out DIR writes every FMU there is (FMI 2.0 and, "
                    "under fmi3/, FMI 3.0) into DIR: built for "
                    "this machine in a source checkout, copied from the package when quadfmu "
                    "was installed from a wheel (which carries them, built when it was).",
        epilog="examples:\n"
               "  quadfmu build\n"
               "  quadfmu build --out fmus/\n"
               "  quadfmu build --output /tmp/Quadcopter.fmu --cc clang\n",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--output", "-o", type=Path, default=None,
                       help="where to write the FMU (default: dist/Quadcopter.fmu)")
    where.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="write every FMU into DIR (made if missing): Quadcopter.fmu, ...")
    p.add_argument("--cc", help="C compiler (default: $CC, then cc, gcc, clang)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_build)


def _guid(path: Path) -> str:
    from fmpy import read_model_description

    return read_model_description(str(path), validate=False).guid


def _run_build(args) -> int:
    from quadfmu import fmu, system

    progress = _progress(args)
    started = time.perf_counter()
    if fmu.installed_dir() is not None:
        return _write_installed(args, progress, started)
    if args.out is not None:
        out = _output_dir("--out", args.out)
        progress(f"building every FMU into {out}")
        paths = fmu.build_all(out, cc=args.cc, systems=system.ssp_artefacts())
        for path in paths:
            if path.suffix == ".fmu":
                print(f"wrote {path} (GUID {_guid(path)})")
            elif path.suffix == ".ssp":
                print(f"wrote {path}")
        print(f"done in {time.perf_counter() - started:.1f} s")
        return 0
    if args.output is not None:
        output = _existing_parent("--output", args.output)
    else:
        output = fmu.DEFAULT_FMU
        output.parent.mkdir(parents=True, exist_ok=True)  # dist/ of the checkout
    progress(f"building {output}")
    path = fmu.build(output, cc=args.cc)
    print(f"wrote {path} (GUID {_guid(path)}) in {time.perf_counter() - started:.1f} s")
    return 0


def _write_installed(args, progress, started: float) -> int:
    """quadfmu installed from a wheel: its FMUs were built with it, so build writes copies."""
    import shutil

    from quadfmu import fmu

    if args.cc is not None:
        raise UsageError(f"--cc {args.cc}: this quadfmu was installed with its FMUs built; "
                         "there is nothing to compile (quadfmu fmu-path shows them)")
    if args.out is None and args.output is None:
        raise UsageError("this quadfmu was installed with its FMUs built: write them with "
                         "--out DIR (or one with --output FILE); quadfmu fmu-path shows them")
    if args.out is not None:
        paths = fmu.copy_fmus(_output_dir("--out", args.out))
    else:
        from quadfmu.files import atomic_write

        source = fmu.fmu_path()
        paths = [atomic_write(_existing_parent("--output", args.output),
                              lambda tmp: shutil.copyfile(source, tmp))]
    for path in paths:
        print(f"wrote {path}" + (f" (GUID {_guid(path)})" if path.suffix == ".fmu" else ""))
    progress(f"copied from {fmu.installed_dir()} in {time.perf_counter() - started:.1f} s")
    return 0


def _output_dir(option: str, path: Path) -> Path:
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a directory")
    return make_directory(path)


# ---- fmu-path -----------------------------------------------------------------------------


def _add_fmu_path(sub):
    p = sub.add_parser(
        "fmu-path", help="print where an FMU is, for fmpy and tools outside Python",
        formatter_class=_Formatter,
        description="Print the path of an FMU: the one installed with quadfmu, or in a "
                    "source checkout dist/'s, built first if it is missing or stale. Only "
                    "the path goes to stdout, so that other tools can take it.",
        epilog="examples:\n"
               '  fmpy simulate "$(quadfmu fmu-path)" --start-values n2 3759 n4 3761\n'
               "  quadfmu fmu-path --fmi 3\n"
               "  quadfmu fmu-path --name QuadController\n",
    )
    p.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="the FMI version (default 2)")
    p.add_argument("--name", default="Quadcopter",
                   help="the model: Quadcopter (default), QuadController, QuadClosedLoop, "
                        "QuadSensors, QuadEstimator")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_fmu_path)


def _run_fmu_path(args) -> int:
    from quadfmu import fmu

    print(fmu.fmu_path(args.name, f"{args.fmi}.0", progress=_progress(args)))
    return 0


# ---- simulate -----------------------------------------------------------------------------

SIMULATE_HELP = "simulate a Table 1 case, constant rpm or an input file"
_SUMMARY = ("X", "Y", "Z", "phi", "theta", "psi", "U1", "U2", "U3", "U4")
# Added to the summary of a run in input_mode 2 (motors and battery).
_SUMMARY_MOTORS = ("n1_actual", "i1", "V_batt", "I_batt", "SoC", "P_batt")


def _add_simulate(sub, *, load: bool):
    if not load:  # `quadfmu --help` lists it without importing the paper's tables (numpy)
        sub.add_parser("simulate", help=SIMULATE_HELP)
        return
    from quadfmu import paper

    cases = "; ".join(f"{c}: " + " ".join(f"{n:g}" for n in rpm)
                      for c, rpm in paper.CASES.items())
    p = sub.add_parser(
        "simulate", help=SIMULATE_HELP,
        formatter_class=_Formatter,
        description="Simulate the quadcopter and write the result as CSV (and the "
                    "metadata as CSV.json). Without --output, print the final state.\n"
                    f"Table 1 cases (n1 n2 n3 n4 in rpm): {cases}.",
        epilog="examples:\n"
               "  quadfmu simulate --case 2\n"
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
    p.add_argument("--stop-time", type=_seconds, default=5.0, metavar="S",
                   help="end of the run, s (default 5)")
    p.add_argument("--step", type=_seconds, default=0.01, metavar="H",
                   help="communication step, s (default 0.01)")
    p.add_argument("--param-set", metavar="NAME|TOML",
                   help="vehicle parameters: paper (default), os4, crazyflie2, f450 or a TOML file")
    p.add_argument("--param", type=_name_value, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="override one parameter (repeatable), e.g. m=1.2, internal_step=1e-4")
    p.add_argument("--formulation", choices=("body", "hybrid", "1", "2"),
                   help="body frame, eq. (24) (default), or hybrid frame, eq. (27)")
    p.add_argument("--initial", type=_name_value, action="append", default=[],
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
    p.add_argument("--fmu", type=Path, help="the FMU to run (default: dist/Quadcopter.fmu)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_simulate)


def _run_simulate(args) -> int:
    from quadfmu import paper
    from quadfmu.simulation import check, simulate

    progress = _progress(args)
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
    options = dict(
        stop_time=args.stop_time, step=args.step, parameter_set=args.param_set,
        parameters=dict(args.param) or None, formulation=args.formulation,
        initial=dict(args.initial) or None, outputs=outputs,
        interpolation="hold" if args.hold else "linear", throttle=throttle,
    )
    # Check everything the API checks before the (possibly slow) build.
    check(rpm, **options)
    if args.output and args.output != "-":
        _existing_parent("--output", Path(args.output))
    if args.rrd:
        _existing_parent("--rrd", args.rrd)
        _import_viewer("viewer.rerun_export", needed_by="--rrd")  # before the run, not after
    fmu_path = _ensure_fmu(args, progress)
    steps = args.stop_time / args.step
    if steps > 20_000:
        progress(f"simulating {steps:.0f} communication steps")
    started = time.perf_counter()
    result = simulate(rpm, fmu=fmu_path, **options)
    elapsed = time.perf_counter() - started

    _deliver(result, args, progress, elapsed)
    return 0


def _deliver(result, args, progress, elapsed: float) -> None:
    """What simulate and system do with a run: --output (CSV, or '-' for stdout), --plot
    (where the command has it), --rrd, and the summary unless the CSV went to stdout."""
    if args.output == "-":
        sys.stdout.write(_csv_text(result))
    elif args.output:
        out = Path(args.output)
        result.to_csv(out)
        progress(f"wrote {out} ({len(result)} rows) and {out.name}.json in {elapsed:.2f} s")
    if getattr(args, "plot", None):
        from quadfmu.plots import write_run_figures

        paths = write_run_figures(result, args.plot)
        progress(f"wrote {len(paths)} plots to {args.plot}")
    if args.rrd:
        _write_rrd(result, args.rrd)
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


def _write_rrd(result, path: Path) -> None:
    module = _import_viewer("viewer.rerun_export", needed_by="--rrd")
    write_rrd = getattr(module, "write_rrd", None)
    if write_rrd is None:
        raise extras.ExtraMissingError("viewer", "viewer.rerun_export has no "
                                       "write_rrd(result, path)", needed_by="--rrd")
    write_rrd(result, path)


# ---- system -------------------------------------------------------------------------------


def _add_system(sub):
    p = sub.add_parser(
        "system", help="run an SSP system (the quadcopter and its controller)",
        formatter_class=_Formatter,
        description="Run an SSP 1.0 system of co-simulation FMUs, such as dist/QuadHover.ssp "
                    "(the quadcopter flown by QuadController.fmu), with libcosim's fixed-step "
                    "algorithm, and write the quadcopter's run as CSV (and CSV.json) like "
                    "'quadfmu simulate': 'quadfmu view' plays it.",
        epilog="examples:\n"
               "  quadfmu system dist/QuadHover.ssp --stop-time 10 --output run.csv\n"
               "  quadfmu system dist/QuadHover.ssp --set controller.X_ref=1 --rrd run.rrd\n",
    )
    p.add_argument("ssp", type=Path, metavar="FILE.ssp", help="the SSP archive")
    p.add_argument("--stop-time", type=_seconds, default=10.0, metavar="S",
                   help="end of the run, s (default 10)")
    p.add_argument("--step", type=_seconds, default=0.01, metavar="H",
                   help="communication step, s (default 0.01)")
    p.add_argument("--set", type=_name_value, action="append", default=[],
                   metavar="COMPONENT.NAME=VALUE",
                   help="a start value of a component's variable (repeatable), on top of the "
                        "SSD's parameter bindings, e.g. controller.Z_ref=2")
    p.add_argument("--output", "-o", metavar="CSV",
                   help="write the result to this CSV ('-' for stdout)")
    p.add_argument("--rrd", type=Path, metavar="PATH",
                   help="write a rerun recording (needs the viewer extra)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_system)


def _run_system(args) -> int:
    from quadfmu import system

    progress = _progress(args)
    start_values: dict[str, dict[str, float]] = {}
    for name, value in args.set:
        component, dot, variable = name.partition(".")
        if not dot or not component or not variable:
            raise UsageError(f"--set {name}={value:g}: expected COMPONENT.NAME=VALUE")
        start_values.setdefault(component, {})[variable] = value
    if args.output and args.output != "-":
        _existing_parent("--output", Path(args.output))
    if args.rrd:
        _existing_parent("--rrd", args.rrd)
        _import_viewer("viewer.rerun_export", needed_by="--rrd")  # before the run, not after
    started = time.perf_counter()
    result = system.run(args.ssp, stop_time=args.stop_time, step=args.step,
                        start_values=start_values)
    elapsed = time.perf_counter() - started
    _deliver(result, args, progress, elapsed)
    return 0


# ---- paper --------------------------------------------------------------------------------


def _add_paper(sub):
    p = sub.add_parser(
        "paper", help="the paper's four cases: Figures 5-14 and a report",
        formatter_class=_Formatter,
        description="Run the four cases of Table 1 and write the paper's Figures 5 to 14 "
                    "(fig05_U1.png ... fig14_psi.png: one curve per case, solid, medium "
                    "dashed, short dashed, dash-dotted, each with its own markers so that "
                    "coinciding cases show; the paper's polynomial fit dotted), "
                    "figures.json, and report.md / report.html with simulated values "
                    "against the fits at t = 1..5 s.",
        epilog="examples:\n"
               "  quadfmu paper --out paper-out\n"
               "  quadfmu paper --out /tmp/hybrid --formulation hybrid --check\n",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="directory to write into (created if missing)")
    p.add_argument("--param-set", metavar="NAME|TOML",
                   help="vehicle parameters (default: the paper set)")
    p.add_argument("--formulation", choices=("body", "hybrid", "1", "2"),
                   help="body frame, eq. (24) (default), or hybrid frame, eq. (27)")
    p.add_argument("--check", action="store_true",
                   help="exit with status 1 when a fit is missed inside its window")
    p.add_argument("--fmu", type=Path, help="the FMU to run (default: dist/Quadcopter.fmu)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_paper)


def _run_paper(args) -> int:
    from quadfmu import parameters
    from quadfmu.report import write_report

    progress = _progress(args)
    started = time.perf_counter()
    if args.param_set is not None:
        parameters.load(args.param_set)  # a bad name fails before anything is written
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    fmu_path = _ensure_fmu(args, progress)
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
        return EXIT_FAILED
    return 0


# ---- info ---------------------------------------------------------------------------------


# ---- endurance ----------------------------------------------------------------------------


def _add_endurance(sub):
    p = sub.add_parser(
        "endurance", help="hover endurance of a parameter set with motors and battery",
        formatter_class=_Formatter,
        description="Hover the vehicle in input_mode 2 (motors and battery) until its pack "
                    "is empty: every communication step the four throttles come from the "
                    "inverse motor model for the hover speed at the measured pack voltage. "
                    "Prints the hover current and power and the times to 80 % drawn (the "
                    "usual landing point) and to empty. docs/motors-and-battery.md compares "
                    "them with published figures.",
        epilog="examples:\n"
               "  quadfmu endurance --param-set f450\n"
               "  quadfmu endurance --param-set f450 --step 0.5\n"
               "  quadfmu endurance --param m=1.2 --param capacity=3000\n",
    )
    p.add_argument("--param-set", metavar="NAME|TOML", default="f450",
                   help="a parameter set with motors and battery (default f450)")
    p.add_argument("--param", type=_name_value, action="append", default=[],
                   metavar="NAME=VALUE",
                   help="override one parameter of the set (repeatable), e.g. m=1.2, "
                        "capacity=3000 (mAh)")
    p.add_argument("--step", type=_seconds, default=0.1, metavar="H",
                   help="communication step, s (default 0.1)")
    p.add_argument("--fmu", type=Path, help="the FMU to run (default: dist/Quadcopter.fmu)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_endurance)


def _run_endurance(args) -> int:
    from quadfmu import parameters
    from quadfmu.motors import endurance

    parameters.load(args.param_set)  # a wrong name fails before the build
    fmu_path = _ensure_fmu(args, _progress(args))
    print(endurance(args.param_set, parameters=dict(args.param) or None, step=args.step,
                    fmu=fmu_path).summary())
    return 0


def _add_info(sub):
    p = sub.add_parser(
        "info", help="the FMU's variables, units, parameters and capabilities",
        formatter_class=_Formatter,
        description="Print what the built FMU declares (read from its modelDescription.xml "
                    "by fmpy), and the parameter sets with their hover rotor speed.",
        epilog="examples:\n"
               "  quadfmu info\n"
               "  quadfmu info --fmu /tmp/Quadcopter.fmu\n"
               "  quadfmu info | less\n",
    )
    p.add_argument("--fmu", type=Path, help="the FMU to describe (default: dist/Quadcopter.fmu)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(run=_run_info)


def _run_info(args) -> int:
    from fmpy import read_model_description

    from quadfmu import parameters

    path = _ensure_fmu(args, _progress(args))
    md = read_model_description(str(path), validate=False)
    interfaces = [(title, i) for title, i in (("Model Exchange", md.modelExchange),
                                              ("co-simulation", md.coSimulation)) if i]
    rows = [
        ("file", str(path)),
        ("GUID", md.guid),
        ("FMI", f"{md.fmiVersion}: " + " and ".join(t for t, _ in interfaces)
         + ", model identifier " + interfaces[0][1].modelIdentifier),
        ("generated by", f"{md.generationTool} ({md.generationDateAndTime or 'no date'})"),
    ]
    flags = ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
             "canSerializeFMUstate", "canInterpolateInputs", "canBeInstantiatedOnlyOncePerProcess",
             "needsExecutionTool", "providesDirectionalDerivative")
    for title, interface in interfaces:
        rows += [(title if k == 0 else "", f"{name}={'yes' if getattr(interface, name) else 'no'}")
                 for k, name in enumerate(n for n in flags if hasattr(interface, n))]
    de = md.defaultExperiment
    if de is not None:
        rows.append(("default run", f"start {de.startTime} s, stop {de.stopTime} s, "
                                    f"step {de.stepSize} s"))
    print(f"{md.modelName}: {md.description}")
    width = max(len(label) for label, _ in rows)
    for label, value in rows:
        print(f"  {label:<{width}}  {value}")
    print()
    groups = (("inputs", "input"), ("outputs", "output"), ("parameters", "parameter"))
    named = [v for v in md.modelVariables if v.causality in dict(groups).values()]
    def start_of(v):
        return f"start {v.start}" if v.start is not None else v.initial or ""

    name_width = max(len(v.name) for v in named)
    unit_width = max(len(v.unit or v.type) for v in named)
    start_width = max(len(start_of(v)) for v in named)
    for title, causality in groups:
        variables = [v for v in named if v.causality == causality]
        print(f"{title} ({len(variables)}):")
        for v in variables:
            unit = v.unit or ("" if v.type == "Real" else v.type)
            print(f"  {v.name:<{name_width}}  {unit:<{unit_width}}  "
                  f"{start_of(v):<{start_width}}  {v.description or ''}".rstrip())
        print()
    print("parameter sets:")
    for name in parameters.available():
        s = parameters.load(name)
        print(f"  {name:<11} hover {s.hover_rpm:8.1f} rpm  {s.title}")
    return 0


# ---- sweep (quadfmu.sweep) ---------------------------------------------------------------


SWEEP_HELP = "parameter sweeps and Monte Carlo over the batch path (the sweep extra)"


def _add_sweep(sub, *, load: bool):
    """`quadfmu sweep`, whose options quadfmu.sweep defines: imported only when the command
    is given, and then a missing pandas, pyarrow or tqdm is said as the extra to install,
    for `quadfmu sweep --help` too, rather than a parser without options."""
    if not load:
        sub.add_parser("sweep", help=SWEEP_HELP)
        return
    extras.require("sweep", *extras.MODULES["sweep"], needed_by="quadfmu sweep")
    from quadfmu.sweep import (
        SWEEP_DESCRIPTION,
        SWEEP_EPILOG,
        add_sweep_arguments,
        run_sweep_command,
    )

    p = sub.add_parser("sweep", help=SWEEP_HELP, formatter_class=_Formatter,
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
            fans = _import_viewer("viewer.sweep_view", needed_by="--rrd")
            module = _import_viewer("viewer.rerun_export", needed_by="--rrd")
        code = run_sweep_command(args)
        if code == 0 and args.rrd is not None:
            args.rrd.parent.mkdir(parents=True, exist_ok=True)
            module.write_fan_rrd(fans.load_fan(args.out), args.rrd)
            print(f"wrote {args.rrd}")
        return code

    p.set_defaults(run=run)


# ---- view (the viewer package) ------------------------------------------------------------


def _import_viewer(module: str, *, needed_by: str):
    """A module of the viewer package, or ExtraMissingError naming the viewer extra."""
    (imported,) = extras.require("viewer", module, needed_by=needed_by)
    return imported


VIEW_HELP = "show a run in the 3-D viewer (the viewer extra)"


def _add_view(sub, *, load: bool):
    description = "Show a run in the 3-D viewer (the viewer/ package, `viewer` extra)."
    p = sub.add_parser("view", help=VIEW_HELP,
                       formatter_class=_Formatter, description=description,
                       epilog="examples:\n"
                              "  quadfmu view --case 2                play case 2 of Table 1\n"
                              "  quadfmu view run.csv --speed 0.5     play a CSV of quadfmu "
                              "simulate\n"
                              "  quadfmu view --live                  fly the FMU from the "
                              "browser\n"
                              "  quadfmu view --case 4 --export run.html   a page that plays "
                              "the run\n")
    if not load:
        return
    module = _import_viewer("viewer.cli", needed_by="quadfmu view")
    add_arguments = getattr(module, "add_view_arguments", None)
    run_view = getattr(module, "run_view", None)
    if add_arguments is None or run_view is None:
        raise extras.ExtraMissingError(
            "viewer", "viewer.cli lacks add_view_arguments(parser) or "
            "run_view(args, result_loader)", needed_by="quadfmu view")
    add_arguments(p)

    def run(args):
        # The viewer's modules import viser and rerun when they run, not with viewer.cli.
        extras.require("viewer", *extras.MODULES["viewer"], needed_by="quadfmu view")
        return run_view(args, load_result) or 0

    p.set_defaults(run=run)


def _command(argv: list[str]) -> str | None:
    """The command word of argv (the first that is not an option), or None."""
    words = [a for a in argv if not a.startswith("-")]
    return words[0] if words else None


# ---- main ---------------------------------------------------------------------------------


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of `quadfmu`; the commands whose options need heavy imports (simulate,
    sweep, view) get them only when `command` names them (see _command)."""
    parser = _Parser(
        prog="quadfmu",
        formatter_class=_Formatter,
        description="The '+' quadcopter of Benić, Piljek and Kotarski (2016) as an FMI 2.0 "
                    "co-simulation FMU: build it, simulate it, reproduce the paper.",
        epilog="examples:\n"
               "  quadfmu paper --out paper-out          # the paper's Figures 5-14 + report\n"
               "  quadfmu simulate --case 2 --output run.csv\n"
               "  quadfmu system dist/QuadHover.ssp --stop-time 10 --output run.csv\n"
               "  quadfmu info\n"
               "  quadfmu sweep --vary m=5% --samples 1000 --case 2 --out sweep-out\n"
               "  fmpy simulate dist/Quadcopter.fmu --start-values n2 3759 n4 3761\n"
               "\n"
               "Run 'quadfmu COMMAND --help' for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"quadfmu {quadfmu.__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    _add_build(sub)
    _add_fmu_path(sub)
    _add_simulate(sub, load=command == "simulate")
    _add_system(sub)
    _add_paper(sub)
    _add_info(sub)
    _add_endurance(sub)
    _add_sweep(sub, load=command == "sweep")
    _add_view(sub, load=command == "view")
    from quadfmu.sitl.command import add_parser as add_sitl  # argparse alone until it runs

    add_sitl(sub, _Formatter)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser(_command(argv))
        args = parser.parse_args(argv)
        run = getattr(args, "run", None)
        if run is None:
            raise UsageError("no command given: use build, fmu-path, simulate, system, paper, "
                             "info, sweep, view or sitl (see 'quadfmu --help')")
        status = int(run(args) or 0)
        sys.stdout.flush()  # here, so that a closed pipe is seen below, not at exit
        return status
    except BrokenPipeError:
        return _closed_pipe()
    except FileWriteError as exc:  # a file the user asked for could not be written
        _error(exc)
        return EXIT_FAILED
    except (ValueError, QuadFMUError) as exc:
        _error(exc)
        return EXIT_FAILED if isinstance(exc, RuntimeError) else EXIT_BAD_INPUT
    except FMUBuildError as exc:
        # A build error carries the compiler's output: keep it, after the one-line summary.
        lines = str(exc).splitlines() or [""]
        _error(lines[0])
        for line in lines[1:]:
            print(f"  {line}", file=sys.stderr)
        return EXIT_FAILED
    except FileNotFoundError as exc:  # a path the user gave (--fmu, --param-set, ...)
        name = getattr(exc, "filename", None)
        _error(f"{exc.strerror}: {name}" if name and exc.strerror else exc)
        return EXIT_BAD_INPUT
    except OSError as exc:
        name = getattr(exc, "filename", None)
        _error(f"{exc.strerror}: {name}" if name and exc.strerror else exc)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("quadfmu: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("QUADFMU_DEBUG"):
            raise
        _error(f"internal error: {type(exc).__name__}: {exc} "
               "(set QUADFMU_DEBUG=1 for the traceback)")
        return 3


def _closed_pipe() -> int:
    """The reader of stdout went away (`quadfmu info | head -1`): end quietly, as Unix
    tools do, with the status of a process killed by SIGPIPE (128 + 13)."""
    # Python flushes stdout once more at exit: point it at /dev/null so that flush is quiet.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return 128 + 13


def _error(message) -> None:
    """`quadfmu: error: <message>` on one line of stderr."""
    text = " ".join(str(message).split())
    print(f"quadfmu: error: {text}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
