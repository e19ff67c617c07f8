"""The value checks every module shares, with one message form: the input's name, the value
as given, what it must be ("step = -0.01 must be a finite number > 0 (s)", "n1 = nan at
t = 0 s is not a finite number of rpm").

This module sits on the lowest floor (it imports errors alone), so the model, the FMU
runner, the batch core and the CLI all check a number the same way.
"""

from __future__ import annotations

import math

from quadfmu.errors import OptionError


def _number(name: str, value, error: type[Exception], where: str) -> float:
    if isinstance(value, bool):
        raise error(f"{name} = {value!r}{where} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise error(f"{name} = {value!r}{where} is not a number") from None


def finite_number(name: str, value, *, error: type[Exception] = OptionError, where: str = "",
                  unit: str = "") -> float:
    """`value` as a float if it is a finite number, else `error` naming it; `where`
    ("at t = 1 s") says where it came from, `unit` ("rpm") what it counts. A bool is not a
    number here."""
    where = f" {where}" if where else ""
    number = _number(name, value, error, where)
    if not math.isfinite(number):
        of = f" of {unit}" if unit else ""
        raise error(f"{name} = {number}{where} is not a finite number{of}")
    return number


def positive_number(name: str, value, *, error: type[Exception] = OptionError,
                    allow_zero: bool = False, unit: str = "") -> float:
    """`value` as a float if it is a finite number > 0 (>= 0 with allow_zero), else `error`
    naming it; `unit` ("s", "m/s") goes in the message. A bool is not a number here."""
    number = _number(name, value, error, "")
    if not math.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise error(f"{name} = {value!r} must be a finite number {bound}"
                    f"{f' ({unit})' if unit else ''}")
    return number
