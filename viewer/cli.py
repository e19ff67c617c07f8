"""`quadfmu view` and `python -m quadfmu.viewer`: the command line over the viewer.

The quadfmu CLI wires its `view` command with

    add_view_arguments(subparser)
    ...
    return run_view(args, result_loader)

where `result_loader(case) -> result` runs a Table 1 case through the quadfmu API (any
result `trajectory.from_result` takes). Without a loader the viewer calls quadfmu.simulate
itself. `python -m quadfmu.viewer` is the same command on its own.

Examples:
    python -m quadfmu.viewer --case 2                  play case 2 of Table 1
    python -m quadfmu.viewer run.csv --speed 0.5       play a CSV written by `quadfmu simulate`
    python -m quadfmu.viewer --live                    fly the FMU live from the browser (mode:
                                                       open loop, or closed loop by LQR or PID)
    python -m quadfmu.viewer --live --case 3           ... starting from case 3's rotor speeds
    python -m quadfmu.viewer --case 4 --export run.html   a page that plays the run, no Python
    python -m quadfmu.viewer body.csv hybrid.csv       compare runs: one scene, one timeline,
                                                       their curves overlaid (CSVs and --case mix)
    python -m quadfmu.viewer --case 2 --case 3 --export cmp.rrd   the comparison as a rerun file
    python -m quadfmu.viewer --sweep runs/mass         a sweep's kept trajectories as a fan of
                                                       trails coloured by its first varied input
"""

from __future__ import annotations

import argparse
import inspect
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from quadfmu.errors import QuadFMUError
from quadfmu.model.paper import CASES

from .trajectory import (
    Trajectory,
    TrajectoryError,
    from_result,
    load_parameter_set,
    read_csv,
    simulate_run,
)

PROG = "quadfmu view"


def add_view_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Adds the viewer's options to `parser` (a `quadfmu view` subparser or its own)."""
    source = parser.add_argument_group(
        "what to show (CSVs and cases mix: several are compared in one scene)")
    source.add_argument(
        "csv",
        nargs="*",
        type=Path,
        metavar="CSV",
        help="a CSV written by `quadfmu simulate` (columns time, X, Y, ...)",
    )
    source.add_argument(
        "--csv", dest="csv_option", type=Path, action="append", metavar="PATH",
        help="the same, as an option (repeatable)",
    )
    source.add_argument(
        "--case",
        type=int,
        action="append",
        choices=(1, 2, 3, 4),
        help="a case of the paper's Table 1 (repeatable; with --live: its rotor speeds)",
    )
    source.add_argument(
        "--rpm",
        type=float,
        nargs=4,
        metavar=("N1", "N2", "N3", "N4"),
        help="constant rotor speeds, rpm (with --live: the initial ones)",
    )
    source.add_argument(
        "--sweep",
        type=Path,
        metavar="DIR",
        help="a sweep's directory (`quadfmu sweep --trajectories`): its kept trajectories "
        "as a fan of trails coloured by a varied input",
    )
    source.add_argument(
        "--colour-by",
        metavar="NAME",
        help="with --sweep: the varied input (or summary column) the trails are coloured "
        "by (default: the first varied input)",
    )
    source.add_argument(
        "--live",
        action="store_true",
        help="fly the FMU live: it steps in real time in the server, in open loop from "
        "sliders for n1..n4 and the U1..U4 mixer, or in closed loop by the LQR or PID "
        "flying to setpoint sliders for X, Y, Z and yaw",
    )
    run = parser.add_argument_group("simulation")
    run.add_argument(
        "--param-set",
        default="paper",
        metavar="NAME",
        help="parameter set by name or .toml path (default: paper)",
    )
    run.add_argument(
        "--stop-time",
        type=float,
        default=5.0,
        metavar="S",
        help="length of a --case or --rpm run, s (default: 5)",
    )
    run.add_argument(
        "--step",
        type=float,
        default=0.01,
        metavar="S",
        help="communication step, s (default: 0.01)",
    )
    serve = parser.add_argument_group("serving")
    serve.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default: 127.0.0.1, this machine only)",
    )
    serve.add_argument(
        "--port",
        type=int,
        default=8080,
        help="port to bind; the next free one if taken, 0 for any (default: 8080)",
    )
    serve.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="playback or live speed, times real time (default: 1)",
    )
    serve.add_argument(
        "--no-loop",
        dest="loop",
        action="store_false",
        help="stop at the end of the run instead of starting over",
    )
    serve.add_argument("--paused", action="store_true", help="start paused (playback)")
    serve.add_argument(
        "--pixel-ratio",
        type=float,
        default=None,
        metavar="R",
        help="draw the 3D view at R pixels per screen pixel (the URL printed carries it): "
        "0.5 or 0.75 play smoother in a browser without a GPU (docs/viewer.md)",
    )
    serve.add_argument(
        "--export",
        type=Path,
        metavar="PATH",
        help="write the run(s) or the sweep instead of serving: .html a page that plays "
        "in a browser on its own, .viser viser's scene recording, .rrd a rerun recording",
    )
    serve.add_argument(
        "--rerun-url",
        metavar="URL",
        default=None,
        help="also send to a rerun viewer you started, e.g. "
        "rerun+http://127.0.0.1:9876/proxy for `rerun --bind 127.0.0.1`",
    )
    # What --export refuses (_check_export_options): the serving options and their defaults,
    # read off the group itself.
    parser.set_defaults(serving_options={
        a.dest: (a.option_strings[0], a.default) for a in serve._group_actions
        if a.dest != "export"})
    return parser


def _check_export_options(args) -> None:
    """An exported file plays in the reader's own player (its speed box, its loop): none of
    the serving options reaches it, so a serving option given with --export is refused."""
    given = [flag for name, (flag, default) in getattr(args, "serving_options", {}).items()
             if getattr(args, name, default) != default]
    if args.export and given:
        raise TrajectoryError(f"{' and '.join(given)}: for serving a run; --export "
                              f"{args.export} writes a file that plays in its own player (its "
                              "speed box and loop), so leave them out")


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr, flush=True)
    return 2


def _sources(args) -> list[tuple[str, object]]:
    """What to show, in the order given: ("CSV", path), ("--case", N), ("--rpm", speeds)."""
    out: list[tuple[str, object]] = [("CSV", p) for p in (args.csv or [])]
    out += [("CSV", p) for p in (args.csv_option or [])]
    out += [("--case", c) for c in (args.case or [])]
    if args.rpm is not None:
        out.append(("--rpm", tuple(args.rpm)))
    return out


def _check_sources(args) -> str:
    """"live", "sweep" or "runs", once the arguments are known to fit together."""
    sources = _sources(args)
    if args.live:
        if any(kind == "CSV" for kind, _ in sources) or args.sweep is not None:
            raise TrajectoryError("--live flies the FMU; it takes no CSV or --sweep")
        if len(sources) > 1:
            raise TrajectoryError("--live takes one --case or --rpm to start from, not "
                                  f"{len(sources)}")
        return "live"
    if args.sweep is not None:
        if sources:
            raise TrajectoryError("--sweep shows a sweep; give no CSV, --case or --rpm with it")
        return "sweep"
    if args.colour_by is not None:
        raise TrajectoryError("--colour-by colours a --sweep; there is none")
    if not sources:
        raise TrajectoryError(
            "nothing to show: give --case N, a CSV, --rpm N1 N2 N3 N4, --sweep DIR or --live")
    return "runs"


def _loader_options(result_loader, args) -> dict:
    """The run's options for a loader that takes them (quadfmu's passes them to
    quadfmu.simulate); a plain `loader(case)` gets the case alone."""
    try:
        signature = inspect.signature(result_loader)
    except (TypeError, ValueError):
        return {}
    params = signature.parameters.values()
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params)
    wanted = {"stop_time": args.stop_time, "step": args.step, "parameter_set": args.param_set}
    return {k: v for k, v in wanted.items() if takes_any or k in signature.parameters}


def load_trajectories(args, result_loader: Callable[[int], object] | None,
                      parameters) -> list[Trajectory]:
    """The runs the arguments name, each with the parameter set filling what it lacks."""
    runs = []
    for kind, value in _sources(args):
        if kind == "CSV":
            runs.append(read_csv(value, parameters=parameters))
            continue
        label = f"case {value}" if kind == "--case" else (
            "n = " + " ".join(f"{n:g}" for n in value) + " rpm")
        if kind == "--case" and result_loader is not None:
            result = result_loader(value, **_loader_options(result_loader, args))
            run = from_result(result, label=label)
        else:
            rpm = CASES[value] if kind == "--case" else value
            run = simulate_run(rpm, stop_time=args.stop_time, step=args.step,
                               parameter_set=args.param_set, label=label)
        run.parameters = {**parameters, **run.parameters}
        runs.append(run)
    return runs


def run_view(
    args,
    result_loader: Callable[[int], object] | None = None,
    *,
    stop: threading.Event | None = None,
) -> int:
    """Runs `quadfmu view` with parsed arguments; returns the exit code.

    `stop` (for embedding and tests) ends the server like Ctrl-C does."""
    from . import app

    try:
        kind = _check_sources(args)
        _check_export_options(args)
        if not args.speed > 0:
            raise TrajectoryError(f"--speed must be positive, got {args.speed}")
        if not args.step > 0 or not args.stop_time > 0:
            raise TrajectoryError("--step and --stop-time must be positive")
        parameters = load_parameter_set(args.param_set)
        pixel_ratio = app.check_pixel_ratio(getattr(args, "pixel_ratio", None))
        if kind == "live":
            if args.export:
                raise TrajectoryError("--export writes a finished run; it cannot take --live")
            rpm = args.rpm
            if args.case:
                rpm = CASES[args.case[0]]
            return app.serve_live(
                parameters,
                rpm=None if rpm is None else tuple(rpm),
                host=args.host,
                port=args.port,
                step=args.step,
                speed=args.speed,
                stop=stop,
                rerun_url=args.rerun_url,
                pixel_ratio=pixel_ratio,
            )
        if kind == "sweep":
            from .sweep_view import load_fan

            fan = load_fan(args.sweep, colour_by=args.colour_by)
            if args.export:
                path = app.export_fan(fan, parameters, args.export)
                print(f"{PROG}: wrote {path}", flush=True)
                return 0
            return app.serve_fan(fan, parameters, host=args.host, port=args.port, stop=stop,
                                 rerun_url=args.rerun_url, pixel_ratio=pixel_ratio)
        runs = load_trajectories(args, result_loader, parameters)
        parameters = {**parameters, **runs[0].parameters}
        if args.export:
            path = app.export_runs(runs, parameters, args.export)
            print(f"{PROG}: wrote {path}", flush=True)
            return 0
        return app.serve_run(
            runs,
            parameters,
            host=args.host,
            port=args.port,
            speed=args.speed,
            loop=args.loop,
            playing=not args.paused,
            stop=stop,
            rerun_url=args.rerun_url,
            pixel_ratio=pixel_ratio,
        )
    except (TrajectoryError, QuadFMUError, ValueError, FileNotFoundError) as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False,
        prog=f"python -m {__package__}",
        description="Show a quadfmu run in the browser (viser), or fly the FMU live.",
        epilog="Examples:" + __doc__.split("Examples:", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_view_arguments(parser)
    args = parser.parse_args(argv)
    return run_view(args)
