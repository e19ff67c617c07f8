"""What every `quadfmu` command shares: the parser class, the option types, the checks of
paths, progress on stderr, and the way to the FMU and to the viewer. The command modules
import this one and nothing of each other; it imports no command."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from quadfmu import extras
from quadfmu.errors import UsageError
from quadfmu.files import make_directory

EXIT_BAD_INPUT = 2
EXIT_FAILED = 1


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: no usage dump, a pointer to --help instead; and no
    prefix matching (allow_abbrev=False), so that a short option such as `--param` is
    never read as a longer one (`--param-set`) a command happens to have."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        raise UsageError(f"{message} (see '{self.prog} --help')")


class Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def command_parser(sub, name: str, help: str, *, description: str, examples: str):
    """The parser of `quadfmu NAME`: its help line, description and, under "examples:",
    `examples` (lines "  quadfmu NAME ...\n"), which --help prints as written."""
    return sub.add_parser(name, help=help, formatter_class=Formatter, description=description,
                          epilog="examples:\n" + examples)


def add_fmu_option(parser, *, what: str = "run") -> None:
    """--fmu: the FMU a command runs (or describes), ensure_fmu's default if not given."""
    parser.add_argument("--fmu", type=Path,
                        help=f"the FMU to {what} (default: dist/Quadcopter.fmu)")


def add_formulation_option(parser) -> None:
    """--formulation: the equations of motion the FMU integrates (its `formulation`)."""
    parser.add_argument("--formulation", choices=("body", "hybrid", "1", "2"),
                        help="body frame, eq. (24) (default), or hybrid frame, eq. (27)")


def add_quiet_option(parser) -> None:
    """--quiet: no progress on stderr (progress_printer)."""
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")


def progress_printer(args):
    """A function printing `quadfmu: <message>` to stderr, or doing nothing with --quiet."""
    if getattr(args, "quiet", False):
        return lambda message: None
    return lambda message: print(f"quadfmu: {message}", file=sys.stderr, flush=True)


def name_value(text: str) -> tuple[str, float]:
    """The type of NAME=VALUE options (--param, --initial, --set)."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name.strip()}={value!r}: not a number") from None
    return name.strip(), number


def seconds(text: str) -> float:
    """The type of --stop-time and --step: a positive finite number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number of seconds")
    return value


def existing_parent(option: str, path: Path) -> Path:
    """path, if its directory exists: a typo in a file name must not make folders (as cp
    and fmpy refuse too). Options that name a directory to write into create it."""
    parent = path.parent
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise UsageError(f"{option} {path}: the directory {parent} {what}")
    return path


def output_dir(option: str, path: Path) -> Path:
    """path made if missing, for an option that names a directory to write into."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: exists and is not a directory")
    return make_directory(path)


def ensure_fmu(args, progress):
    """The FMU to run: --fmu as given, else dist/Quadcopter.fmu, built first if stale."""
    from quadfmu import fmu

    return fmu.ensure_fmu(getattr(args, "fmu", None), progress=progress)


def import_viewer(module: str, *, needed_by: str):
    """A module of the viewer package, or ExtraMissingError naming the viewer extra."""
    (imported,) = extras.require("viewer", module, needed_by=needed_by)
    return imported


def write_rrd(result, path: Path) -> None:
    """`--rrd`: the run as a rerun recording, by the viewer's write_rrd(result, path)."""
    module = import_viewer("quadfmu.viewer.rerun_export", needed_by="--rrd")
    write = getattr(module, "write_rrd", None)
    if write is None:
        raise extras.missing("viewer", "quadfmu.viewer.rerun_export has no write_rrd(result, path)",
                             needed_by="--rrd")
    write(result, path)
