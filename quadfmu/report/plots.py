"""Figures of a run, drawn with matplotlib's Agg canvas (no display, no pyplot state).

`run_figures` draws the four panels `quadfmu simulate --plot DIR` writes; `save_png` writes
any figure atomically. The paper's Figures 5-14 are drawn by quadfmu.report.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadfmu.files import atomic_write, make_directory
from quadfmu.fmu.result import Result

ANGLES = ("phi", "theta", "psi")

# The quantities of `quadfmu simulate --plot`: file stem, title, variables, y label.
PANELS = (
    ("position", "Position of the centre of gravity (E-frame)", ("X", "Y", "Z"), "m"),
    ("attitude", "Roll, pitch and yaw", ANGLES, "deg"),
    ("controls", "Controllable variables U1..U4", ("U1", "U2", "U3", "U4"), "N, N.m"),
    ("rotor_speeds", "Rotor speeds", ("n1", "n2", "n3", "n4"), "rpm"),
)


def new_figure(width: float = 6.4, height: float = 4.0):
    """A Figure attached to an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def display_values(result: Result, name: str) -> np.ndarray:
    """The variable as plotted: angles in degrees, everything else in its own unit."""
    values = result[name]
    return np.degrees(values) if name in ANGLES else values


def run_figures(result: Result) -> dict[str, object]:
    """stem -> Figure for each panel whose variables the result holds."""
    figures = {}
    for stem, title, names, unit in PANELS:
        present = [n for n in names if n in result]
        if not present:
            continue
        figure = new_figure()
        if stem == "controls":
            axes = figure.subplots(2, 1, sharex=True)
            thrust = [n for n in present if n == "U1"]
            torques = [n for n in present if n != "U1"]
            for ax, group, label in ((axes[0], thrust, "N"), (axes[1], torques, "N·m")):
                for name in group:
                    ax.plot(result.time, result[name], label=name)
                ax.set_ylabel(label)
                if group:
                    ax.legend(loc="best")
                ax.grid(True, alpha=0.3)
            axes[-1].set_xlabel("t [s]")
            axes[0].set_title(title)
        else:
            ax = figure.subplots()
            for name in present:
                ax.plot(result.time, display_values(result, name), label=name)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(unit)
            ax.set_title(title)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best")
        figures[stem] = figure
    return figures


def save_png(figure, path: Path, *, dpi: int = 110) -> Path:
    """Writes the figure as PNG at `path`, atomically (quadfmu.files.atomic_write)."""
    return atomic_write(path, lambda tmp: figure.savefig(
        tmp, format="png", dpi=dpi, metadata={"Software": "quadfmu"}))


def write_run_figures(result: Result, directory: Path) -> list[Path]:
    """The panels of `run_figures` as DIR/<stem>.png; returns the paths written."""
    directory = make_directory(directory)
    return [save_png(fig, directory / f"{stem}.png") for stem, fig in run_figures(result).items()]
