"""`quadfmu sweep` (and `python -m quadfmu.sweep`): the options, the spec they build, the
run and its short report."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Iterable

import numpy as np

from quadfmu.errors import OptionError, QuadFMUError
from quadfmu.sweep.errors import SweepInterrupted
from quadfmu.sweep.rules import _number
from quadfmu.sweep.schedule import SweepResult, run_sweep
from quadfmu.sweep.spec import SweepSpec

SWEEP_DESCRIPTION = (
    "Fly many flights through the native batch path (or a Dask cluster) and write one row "
    "of summary metrics per flight to Parquet. A rerun with the same spec and --out resumes."
)

SWEEP_EPILOG = """\
examples:
  # 1000 random draws: mass within +-5 %, roll inertia in a range, Table 1 case 2
  quadfmu sweep --vary m=5% --vary Ixx=0.014:0.017 --samples 1000 --case 2 \\
      --box 1.0 --out runs/mass
  # a 5 x 5 grid over b and d, flown for each of the four Table 1 cases
  quadfmu sweep --vary b=2% --vary d=10% --grid 5 --case 1 --case 2 --case 3 --case 4 \\
      --stop-time 5 --out runs/bd
  # initial height and roll (normal, sd 0.05 rad), explicit rotor speeds, trajectories
  quadfmu sweep --vary Z0=0:2 --vary phi0=~0.05 --samples 200 --set Jtp=0 \\
      --rpm 3760 3760 3760 3760 --trajectories --csv --out runs/start
  # the same sweep from a spec file, on a Dask cluster
  quadfmu sweep --spec sweep.toml --scheduler tcp://127.0.0.1:8786 --out runs/big

vary rules (NAME: a parameter such as m, Ixx, b, d, or an initial value X0 .. r0):
  NAME=P%        uniform within +-P % of the base value     NAME=-2%:5%   asymmetric
  NAME=A:B       uniform on [A, B]                          NAME=V1,V2    these values
  NAME=~S        normal around the base value, sd S (S may be a percentage: ~2%)
  NAME=M~S       normal, mean M, sd S
Interrupt with Ctrl-C (or SIGTERM) and rerun the same command to resume; finished chunks
are not flown again. Output: DIR/summary.parquet (DIR/summary.csv with --csv), and with
--trajectories DIR/trajectories/ (read with pandas.read_parquet). See docs/sweeps.md."""


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Adds the `quadfmu sweep` options to parser (use SWEEP_DESCRIPTION and SWEEP_EPILOG
    with argparse.RawDescriptionHelpFormatter for its help). Every option defaults to None
    so that a --spec file's values show through; the defaults named are SweepSpec's."""
    what = parser.add_argument_group("what to fly")
    what.add_argument("--spec", metavar="FILE",
                      help="a sweep spec, TOML or JSON (or a sweep's manifest.json); the "
                           "options below replace its keys")
    what.add_argument("--vary", action="append", metavar="NAME=RULE",
                      help="an input that varies, e.g. m=5%%, Ixx=0.014:0.017, Z0=~0.1 "
                           "(repeatable; rules below)")
    what.add_argument("--set", dest="fixed", action="append", metavar="NAME=VALUE",
                      help="an input fixed for every run, e.g. Jtp=0 or Z0=2 (repeatable)")
    draws = what.add_mutually_exclusive_group()
    draws.add_argument("--samples", type=int, metavar="N", help="N random draws per input")
    draws.add_argument("--grid", type=int, metavar="K",
                       help="K evenly spaced points per range, runs on the full grid")
    what.add_argument("--seed", type=int, help="seed of the random draws (default 0)")
    what.add_argument("--case", dest="cases", type=int, action="append", metavar="N",
                      help="a Table 1 case, 1-4 (repeatable; default 1 if no --rpm)")
    what.add_argument("--rpm", action="append", nargs="+", metavar="N",
                      help="an explicit set of rotor speeds, rpm: N1 N2 N3 N4 as in "
                           "simulate (or N1,N2,N3,N4); repeatable")
    what.add_argument("--stop-time", type=float, metavar="S", help="flight time, s (5)")
    what.add_argument("--step", type=float, metavar="S",
                      help="communication step, s: the metrics' resolution (0.01)")
    what.add_argument("--internal-step", type=float, metavar="S", help="RK4 sub-step, s (1e-3)")
    what.add_argument("--formulation", choices=("body", "hybrid", "1", "2"),
                      help="body frame, eq. (24) (default), or hybrid frame, eq. (27)")
    what.add_argument("--param-set", metavar="NAME|TOML",
                      help="base parameters: paper (default), os4, crazyflie2 or a TOML file")
    what.add_argument("--box", metavar="H|HX,HY,HZ",
                      help="half-widths, m, of the box around the start: adds t_exit")
    output = parser.add_argument_group("output")
    output.add_argument("--out", metavar="DIR", required=True,
                        help="output directory; a rerun into it resumes")
    output.add_argument("--csv", action="store_true", help="also write DIR/summary.csv")
    output.add_argument("--trajectories", action="store_true", default=None,
                        help="also keep every run's trajectory (DIR/trajectories/)")
    output.add_argument("--record", metavar="X,Y,Z,...",
                        help="keep these outputs in the trajectories, not every one (implies "
                             "--trajectories)")
    output.add_argument("--trajectory-every", type=int, metavar="K",
                        help="keep every K-th communication point of the trajectories (1)")
    output.add_argument("--overwrite", action="store_true",
                        help="discard a previous sweep in DIR instead of resuming it")
    running = parser.add_argument_group("running")
    running.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                         help="run the chunks on this Dask scheduler's workers")
    running.add_argument("--chunk-size", type=int, metavar="N",
                         help="runs per chunk (default: about 1/16 of the sweep)")
    running.add_argument("--threads", type=int, default=0, metavar="N",
                         help="threads per chunk when embedded (default 0: every core)")
    running.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _pairs(items: Iterable[str], flag: str) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise OptionError(f"{flag} {item!r}: expected NAME=VALUE, e.g. Jtp=0")
        out[name.strip()] = _number(value, f"{flag} {item!r}")
    return out


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    """The SweepSpec of parsed `quadfmu sweep` arguments: a --spec file, if any, with the
    options given on the command line replacing its keys."""
    data = SweepSpec.from_file(args.spec).to_dict() if args.spec else {}
    if args.vary:
        data["vary"] = list(args.vary)
    if args.fixed:
        data["fixed"] = _pairs(args.fixed, "--set")
    if args.samples is not None or args.grid is not None:
        data["samples"], data["grid"] = args.samples, args.grid
    if args.cases or args.rpm:
        data["cases"] = list(args.cases or [])
        # Each --rpm is N1 N2 N3 N4 (four words) or N1,N2,N3,N4 (one): the spec reads both.
        data["rpm"] = [" ".join(words) for words in args.rpm or []]
    for key in ("seed", "stop_time", "step", "internal_step", "formulation", "param_set",
                "box", "trajectories", "trajectory_every", "record"):
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    if args.record is not None:
        data["trajectories"] = True
    return SweepSpec.from_dict(data, source="the command line")


@contextlib.contextmanager
def _sigterm_interrupts():
    """SIGTERM raises SweepInterrupted in the main thread, as Ctrl-C raises
    KeyboardInterrupt, so that the sweep stops between chunks' files, not in one."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise SweepInterrupted(signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _report(result: SweepResult) -> str:
    s, spec = result.summary, result.spec
    where = f" -> {result.out / 'summary.parquet'}" if result.out is not None else ""
    lines = [f"{len(s)} runs ({result.computed_runs} flown, {result.reused_runs} reused) "
             f"in {result.seconds:.1f} s{where}"]
    tilt = np.degrees(s["max_tilt"].to_numpy())
    line = (f"failed: {int(s['failed'].sum())}; max tilt: median {np.median(tilt):.3g} deg, "
            f"max {tilt.max():.3g} deg")
    if spec.box is not None:
        left = np.isfinite(s["t_exit"].to_numpy())
        line += f"; left the box: {int(left.sum())} of {len(s)}"
        if left.any():
            line += f" (t_exit median {np.median(s['t_exit'].to_numpy()[left]):.3g} s)"
    lines.append(line)
    return "\n".join(lines)


def run_sweep_command(args: argparse.Namespace) -> int:
    """`quadfmu sweep`: runs the sweep of parsed arguments and prints a short report.
    Bad input raises quadfmu.errors types (the CLI prints them); an interrupted sweep
    prints how to resume and returns 128 + the signal number (130 Ctrl-C, 143 SIGTERM)."""
    spec = spec_from_args(args)
    with _sigterm_interrupts():
        try:
            result = run_sweep(
                spec, args.out, scheduler=args.scheduler, chunk_size=args.chunk_size,
                threads=args.threads, progress=False if args.no_progress else None,
                csv=args.csv, overwrite=args.overwrite)
        except SweepInterrupted as exc:
            print(f"quadfmu sweep: {exc.message()}", file=sys.stderr)
            return 128 + exc.signum
        except KeyboardInterrupt as exc:  # after the flights, as the table was assembled
            signum = getattr(exc, "signum", signal.SIGINT)
            saved = f"; every chunk is saved in {args.out}" if args.out else ""
            print(f"quadfmu sweep: interrupted by {signal.Signals(signum).name} after the "
                  f"flights{saved}: rerun the same sweep to resume", file=sys.stderr)
            return 128 + signum
    print(_report(result))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m quadfmu.sweep``: the same as ``quadfmu sweep``."""
    parser = argparse.ArgumentParser(
        allow_abbrev=False,
        prog="python -m quadfmu.sweep", description=SWEEP_DESCRIPTION, epilog=SWEEP_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_sweep_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_sweep_command(args)
    except QuadFMUError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
