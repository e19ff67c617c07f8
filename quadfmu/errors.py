"""The errors quadfmu raises, each a type a caller can catch and a message a user can act on.

Every error class of quadfmu and its viewer is here and derives from `QuadFMUError` (the
sweep's own, in quadfmu.sweep.errors, derive too); each is also the builtin error a caller
may catch instead. Input problems (a misspelt name, a bad stop time, a malformed input file,
an rpm out of range) are found in Python before the FMU is instantiated and are also
`ValueError`s; `FMUError` is what the FMU itself refused, with the FMU's own log message in
it; building the FMU fails with `FMUBuildError`, writing a file with `FileWriteError` (an
`OSError`). The modules that raise them re-export them where they were defined before
(`quadfmu.fmu.FMUBuildError`, `quadfmu.files.FileWriteError`, ...). Not an error, so not
here: `quadfmu.sweep.SweepInterrupted`, a `KeyboardInterrupt` like Ctrl-C itself.

Standard library and the build's file error only (quadfmu_build.files, itself standard library):
every module of quadfmu may import this one.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from quadfmu_build.files import FileWriteError as _BuildFileWriteError


class QuadFMUError(Exception):
    """Base class of every error quadfmu raises on purpose."""


class OptionError(QuadFMUError, ValueError):
    """An option of `simulate` (or a CLI flag) has a value it cannot take: a stop time or
    step that is not a positive finite number, an unknown formulation or interpolation."""


class UnknownNameError(OptionError):
    """A parameter, output, initial-condition or parameter-set name that does not exist.

    `suggestions` holds the closest valid names (difflib), best first.
    """

    def __init__(self, kind: str, name: str, valid: Iterable[str]):
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        self.suggestions = tuple(closest(name, self.valid))
        super().__init__(self._message())

    def _message(self) -> str:
        text = f"unknown {self.kind} {self.name!r}"
        if self.suggestions:
            text += "; did you mean " + " or ".join(repr(s) for s in self.suggestions) + "?"
        else:
            text += "; valid names: " + ", ".join(self.valid)
        return text


class ParameterValueError(QuadFMUError, ValueError):
    """A parameter or initial value that is not finite or outside its physical range."""


class RpmError(QuadFMUError, ValueError):
    """A rotor speed that is not a finite number in [0, 1e5] rpm, or rotor-speed input
    of a shape quadfmu cannot read."""


class InputFileError(QuadFMUError, ValueError):
    """A rotor-speed input file that cannot be read; the message names line and column."""

    def __init__(self, path, message: str, *, line: int | None = None,
                 column: int | None = None, column_name: str | None = None):
        self.path = str(path)
        self.line = line
        self.column = column
        self.column_name = column_name
        where = self.path
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column}"
            if column_name:
                where += f" ({column_name})"
        super().__init__(f"{where}: {message}")


class ParameterSetError(QuadFMUError, ValueError):
    """A parameter-set file that is malformed: a missing parameter, a wrong unit, a value
    that is not a number, an unknown key."""


class ResultFileError(QuadFMUError, ValueError):
    """A result CSV that `quadfmu.read_csv` cannot read."""


class FMUError(QuadFMUError, RuntimeError):
    """The FMU refused a call. `messages` are the FMU's own log messages (its logger is on),
    `function` the fmi2 function that failed."""

    def __init__(self, function: str, messages: Iterable[str]):
        self.function = function
        self.messages = tuple(messages)
        prefix = f"{function}: "
        text = f"the FMU refused {function}"
        if self.messages:
            text += ": " + "; ".join(m[len(prefix):] if m.startswith(prefix) else m
                                     for m in self.messages)
        super().__init__(text)


class UsageError(QuadFMUError, ValueError):
    """Command-line arguments argparse (or a check of the quadfmu command) rejects."""


class FMUBuildError(QuadFMUError, RuntimeError):
    """The FMU could not be built (no compiler, no fmpy, a compile error). The message's
    first line says what failed; the lines after it are the compiler's output."""


class FMUFileError(QuadFMUError, ValueError):
    """A file given as an FMU (or an SSP) is not one: not a zip archive, truncated, without
    a modelDescription.xml (SystemStructure.ssd) or with one that is not XML. The message
    names the file."""


class ArtefactNotFoundError(QuadFMUError, LookupError):
    """No such FMU (model, FMI version) in this installation or checkout; the message
    lists the ones there are."""


class BatchLibraryError(QuadFMUError, RuntimeError):
    """The batch library is missing, stale beyond rebuilding, or does not match this code."""


class FileWriteError(QuadFMUError, _BuildFileWriteError):
    """A file could not be written (no such folder, no permission, no space): the message
    names the file the caller asked for, never the temporary one beside it. An OSError (the
    build's FileWriteError, whose atomic write quadfmu.files uses), so that code catching
    those still does; the quadfmu command exits with 1 on it."""


class ExtraMissingError(QuadFMUError, RuntimeError):
    """A command needs an extra that is missing or fails to import. The message names the
    extra and `install`, the pip command that fits how quadfmu was installed
    (quadfmu.extras.install_command)."""

    def __init__(self, extra: str, reason: str, *, needed_by: str, install: str):
        self.extra = extra
        super().__init__(f"{needed_by} needs the {extra} extra ({reason}); install it: "
                         f"{install}")


class MalformedPacketError(QuadFMUError, ValueError):
    """A datagram that is not one of ArduPilot's servo packets; says why."""


class TrajectoryError(QuadFMUError, ValueError):
    """A run the viewer cannot show (no time, no position, ragged arrays, bad CSV)."""


def closest(name: str, valid: Iterable[str], n: int = 3) -> list[str]:
    """Up to n valid names closest to `name`, best first; case differences count as close."""
    valid = list(valid)
    by_lower = {v.lower(): v for v in valid}
    exact_case = [by_lower[name.lower()]] if name.lower() in by_lower else []
    similar = difflib.get_close_matches(name, valid, n=n, cutoff=0.6)
    if not similar:
        lowered = difflib.get_close_matches(name.lower(), list(by_lower), n=n, cutoff=0.6)
        similar = [by_lower[s] for s in lowered]
    out = []
    for s in exact_case + similar:
        if s not in out:
            out.append(s)
    return out[:n]
