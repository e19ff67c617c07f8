"""The errors quadfmu raises, each a type a caller can catch and a message a user can act on.

Everything here derives from `QuadFMUError`. Input problems (a misspelt name, a bad stop
time, a malformed input file, an rpm out of range) are found in Python before the FMU is
instantiated and are also `ValueError`s; `FMUError` is what the FMU itself refused, with the
FMU's own log message in it. Building the FMU fails with `quadfmu.fmu.FMUBuildError`.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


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
