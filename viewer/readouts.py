"""The readouts of a sample: the GUI panel's table (time, rotor speeds, U1..U4, position,
attitude; the motors and battery where a run flies on throttles), one column per run, and
the one-line label that follows the vehicle in exports."""

from __future__ import annotations

import math
from collections.abc import Mapping

import viser

from .thrust import ACTUAL_RPM
from .trajectory import CONTROLS, RPM, THROTTLE


def _fmt(value: float | None, spec: str) -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, spec)


def _degrees(value: float | None) -> float | None:
    return None if value is None else math.degrees(value)


# The readout rows: label, the names shown together, their format, unit and conversion.
# A row shows where a run has any of its names; add a row for a new output.
READOUT_ROWS: tuple[tuple[str, tuple[str, ...], str, str, object], ...] = (
    ("time", ("time",), ".2f", "s", None),
    ("n1 · n2 · n3 · n4", RPM, ".1f", "rpm", None),
    ("U1", CONTROLS[:1], ".4f", "N", None),
    ("U2 · U3 · U4", CONTROLS[1:], ".3e", "N·m", None),
    ("X · Y · Z", ("X", "Y", "Z"), ".3f", "m", None),
    ("φ · θ · ψ", ("phi", "theta", "psi"), ".2f", "°", _degrees),
)

# Rows shown where a run flies on throttles (input_mode 2: motors and battery), whose
# battery outputs every run of the FMU carries but only these use.
MOTOR_READOUT_ROWS: tuple[tuple[str, tuple[str, ...], str, str, object], ...] = (
    ("throttle 1 · 2 · 3 · 4", THROTTLE, ".3f", "", None),
    ("n1 · n2 · n3 · n4 actual", ACTUAL_RPM, ".1f", "rpm", None),
    ("i1 · i2 · i3 · i4", ("i1", "i2", "i3", "i4"), ".2f", "A", None),
    ("V_batt", ("V_batt",), ".2f", "V", None),
    ("I_batt", ("I_batt",), ".2f", "A", None),
    ("P_batt", ("P_batt",), ".1f", "W", None),
    ("SoC", ("SoC",), ".3f", "", None),
)


def _readout_cell(sample: Mapping[str, float], names, spec: str, unit: str, convert) -> str:
    values = [sample.get(n) for n in names]
    if convert is not None:
        values = [convert(v) for v in values]
    return f"{' · '.join(_fmt(v, spec) for v in values)} {unit}"


def readout_markdown(sample: Mapping[str, float] | None = None, *,
                     samples: list[Mapping[str, float]] | None = None,
                     labels: list[str] | None = None) -> str:
    """The readouts as a Markdown table: time, rotor speeds, U1..U4, position, attitude;
    one value column per run (`samples` with their `labels`), or one for `sample`."""
    if samples is None:
        samples = [sample or {}]
    header = "| | " + " | ".join(labels or [""] * len(samples)) + " |"
    rule = "|:--|" + "--:|" * len(samples)
    lines = [header, rule]
    throttled = any(THROTTLE[0] in x for x in samples)
    for label, names, spec, unit, convert in READOUT_ROWS + (MOTOR_READOUT_ROWS if throttled
                                                             else ()):
        if len(samples) > 1 and not any(n in x for x in samples for n in names):
            continue
        cells = [_readout_cell(x, names, spec, unit, convert) for x in samples]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def hud_text(sample: Mapping[str, float]) -> str:
    """One line of the readouts for the label that follows the vehicle."""
    angles = " ".join(
        f"{sym} {math.degrees(sample[n]):+.1f}°"
        for sym, n in (("φ", "phi"), ("θ", "theta"), ("ψ", "psi"))
        if n in sample
    )
    return f"t = {sample.get('time', float('nan')):.2f} s  {angles}"


class Readouts:
    """The GUI panel's readouts (time, four rpm, U1..U4, position, roll/pitch/yaw in °), one
    column per run."""

    def __init__(self, server: viser.ViserServer, labels: list[str] | None = None) -> None:
        self.labels = labels if labels and len(labels) > 1 else None
        with server.gui.add_folder("Readouts"):
            self.markdown = server.gui.add_markdown(readout_markdown({}))

    def show(self, sample: Mapping[str, float] | None = None, *, samples=None) -> None:
        self.markdown.content = readout_markdown(sample, samples=samples, labels=self.labels)
