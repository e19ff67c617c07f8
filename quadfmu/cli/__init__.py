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

Every command is one module, registered in COMMANDS below by its name, its line in
`quadfmu --help` and the module, which has ``add_parser(subparsers, help)``: it makes the
command's parser and sets ``run(args) -> exit status`` as its default. A module is imported
only when its command is given, so `quadfmu --help` imports none of them. What the commands
share (the parser class, option types, progress) is quadfmu.cli.options, which imports no
command.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import NamedTuple

# Only light modules here: `quadfmu --help` and `--version` import nothing more (no numpy,
# scipy, matplotlib or fmpy; tests/cli/test_cli_first_steps.py checks). A command imports what
# it needs when it runs, and its parser is made only when that command is given.
import quadfmu
from quadfmu.cli.options import EXIT_BAD_INPUT, EXIT_FAILED, Formatter, Parser
from quadfmu.errors import FileWriteError, FMUBuildError, QuadFMUError, UsageError

__all__ = ["COMMANDS", "EXIT_BAD_INPUT", "EXIT_FAILED", "Command", "UsageError",
           "build_parser", "load_result", "main"]


class Command(NamedTuple):
    name: str
    help: str  # its line in `quadfmu --help`
    module: str  # has add_parser(subparsers, help)


COMMANDS = (
    Command("build", "build the FMUs from fmu_src/, or write them to a folder",
            "quadfmu.cli.build"),
    Command("fmu-path", "print where an FMU is, for fmpy and tools outside Python",
            "quadfmu.cli.fmu_path"),
    Command("simulate", "simulate a Table 1 case, constant rpm or an input file",
            "quadfmu.cli.simulate"),
    Command("system", "run an SSP system (the quadcopter and its controller)",
            "quadfmu.cli.system"),
    Command("paper", "the paper's four cases: Figures 5-14 and a report", "quadfmu.cli.paper"),
    Command("info", "the FMU's variables, units, parameters and capabilities",
            "quadfmu.cli.info"),
    Command("endurance", "hover endurance of a parameter set with motors and battery",
            "quadfmu.cli.endurance"),
    Command("sweep", "parameter sweeps and Monte Carlo over the batch path (the sweep extra)",
            "quadfmu.cli.sweep"),
    Command("view", "show a run in the 3-D viewer (the viewer extra)", "quadfmu.cli.view"),
    Command("sitl", "be ArduPilot's JSON physics backend (software in the loop)",
            "quadfmu.cli.sitl"),
)


def load_result(source=None, /, **options):
    """The result loader `quadfmu view` hands to the viewer (quadfmu.cli.view.load_result)."""
    from quadfmu.cli.view import load_result as load

    return load(source, **options)


def _command(argv: list[str]) -> str | None:
    """The command word of argv (the first that is not an option), or None."""
    words = [a for a in argv if not a.startswith("-")]
    return words[0] if words else None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of `quadfmu`. Every command is listed with its help line; the one that
    `command` names (see _command) gets its full parser from its module."""
    parser = Parser(
        prog="quadfmu",
        formatter_class=Formatter,
        description="The '+' quadcopter of Benić, Piljek and Kotarski (2016) as FMI 2.0 and "
                    "3.0 FMUs, with its controller, sensors and estimator: build them, "
                    "simulate them, reproduce the paper.",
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
    for entry in COMMANDS:
        if entry.name == command:
            importlib.import_module(entry.module).add_parser(sub, entry.help)
        else:
            sub.add_parser(entry.name, help=entry.help)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser(_command(argv))
        args = parser.parse_args(argv)
        run = getattr(args, "run", None)
        if run is None:
            names = [entry.name for entry in COMMANDS]
            raise UsageError(f"no command given: use {', '.join(names[:-1])} or {names[-1]} "
                             "(see 'quadfmu --help')")
        status = int(run(args) or 0)
        sys.stdout.flush()  # here, so that a closed pipe is seen below, not at exit
        return status
    except BrokenPipeError:
        return _closed_pipe()
    except FileWriteError as exc:  # a file the user asked for could not be written
        _error(exc)
        return EXIT_FAILED
    except FMUBuildError as exc:
        # A build error carries the compiler's output: keep it, after the one-line summary.
        lines = str(exc).splitlines() or [""]
        _error(lines[0])
        for line in lines[1:]:
            print(f"  {line}", file=sys.stderr)
        return EXIT_FAILED
    except (ValueError, QuadFMUError) as exc:
        _error(exc)
        return EXIT_FAILED if isinstance(exc, RuntimeError) else EXIT_BAD_INPUT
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
