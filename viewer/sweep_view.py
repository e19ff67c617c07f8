"""A sweep as a picture: its kept trajectories as a fan of thin trails, coloured by one
varied input, with a colour bar.

`load_fan(DIR)` reads a sweep directory through quadfmu.sweep (`read_summary`,
`read_trajectories`, the spec in its manifest) and `draw_fan` puts the trails in a viser
scene, one line-segments node per run (/sweep/run_R), so that a browser's scene tree holds
one trail per kept trajectory. The rerun recording of the same fan is
viewer.rerun_export.log_fan.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .series import hex_colour
from .trails import trail_segments
from .trajectory import POSITION, TrajectoryError

COLOUR_MAP = "viridis"  # perceptually uniform, readable by the colour-blind
FAN_THICKNESS = 1.5  # px: thin, so that fifty trails still read as a fan
# Points per trail at most: a 10 s sweep at 0.01 s keeps 1001, a fan of 500 needs less.
MAX_FAN_POINTS = 400


@dataclass
class Fan:
    """A sweep's kept trajectories: run ids, positions, and the input they are coloured by."""

    directory: Path
    runs: np.ndarray  # (R,) run ids
    positions: list[np.ndarray]  # R arrays (N_r, 3), E-frame, m
    colour_by: str
    values: np.ndarray  # (R,) the input's value per run
    low: float
    high: float
    colours: np.ndarray  # (R, 3) uint8

    def __len__(self) -> int:
        return len(self.runs)

    @property
    def label(self) -> str:
        return f"{self.directory.name}: {len(self)} trajectories by {self.colour_by}"

    def colour_bar_html(self, stops: int = 9) -> str:
        """The colour bar as HTML: a gradient from low to high with both ends labelled."""
        gradient = ", ".join(hex_colour(c) for c in colour_map(np.linspace(0.0, 1.0, stops)))
        return (
            f"<div><b>{self.colour_by}</b></div>"
            f'<div class="quadfmu-colour-bar" style="height:14px;border-radius:3px;'
            f'background:linear-gradient(to right, {gradient})"></div>'
            f'<div style="display:flex;justify-content:space-between;font-size:12px">'
            f"<span>{self.low:.4g}</span><span>{self.high:.4g}</span></div>"
        )


def colour_map(u) -> np.ndarray:
    """RGB (uint8) of the colour map at u in [0, 1]."""
    import matplotlib

    rgba = matplotlib.colormaps[COLOUR_MAP](np.clip(np.asarray(u, dtype=float), 0.0, 1.0))
    return (np.asarray(rgba)[..., :3] * 255).round().astype(np.uint8)


def load_fan(directory: str | Path, *, colour_by: str | None = None) -> Fan:
    """The fan of a sweep directory; `colour_by` a summary column (default: the first
    varied input)."""
    from quadfmu import sweep

    directory = Path(directory)
    if not (directory / "manifest.json").is_file():
        raise TrajectoryError(f"{directory} is no sweep directory (no manifest.json)")
    spec = sweep.SweepSpec.from_file(directory / "manifest.json")
    summary = sweep.read_summary(directory)
    table = sweep.read_trajectories(directory)
    if colour_by is None:
        if not spec.vary:
            raise TrajectoryError(f"{directory}: the sweep varies no input to colour by")
        colour_by = spec.vary[0].name
    if colour_by not in summary.columns:
        raise TrajectoryError(
            f"--colour-by {colour_by!r}: not a column of the sweep's summary "
            f"(varied: {', '.join(v.name for v in spec.vary) or 'none'})")
    runs = np.unique(table["run"].to_numpy())
    if len(runs) == 0:
        raise TrajectoryError(f"{directory} holds no kept trajectories")
    by_run = summary.set_index("run")[colour_by]
    values = by_run.loc[runs].to_numpy(dtype=float)
    xyz = table[list(POSITION)].to_numpy(dtype=float)
    ids = table["run"].to_numpy()
    bounds = np.searchsorted(ids, runs), np.searchsorted(ids, runs, side="right")
    positions = [xyz[a:b] for a, b in zip(*bounds, strict=True)]
    low, high = float(np.min(values)), float(np.max(values))
    span = high - low
    u = (values - low) / span if span > 0 else np.full(len(values), 0.5)
    return Fan(directory, runs, positions, colour_by, values, low, high, colour_map(u))


def thinned(points: np.ndarray, limit: int = MAX_FAN_POINTS) -> np.ndarray:
    if len(points) <= limit:
        return points
    return points[np.unique(np.linspace(0, len(points) - 1, limit).round().astype(int))]


def draw_fan(server, fan: Fan) -> list:
    """One thin trail per run under /sweep, each in its run's colour; returns the nodes."""
    nodes = []
    with server.atomic():
        for run, points, colour in zip(fan.runs, fan.positions, fan.colours, strict=True):
            nodes.append(server.scene.add_line_segments(
                f"/sweep/run_{int(run)}", trail_segments(thinned(points)),
                tuple(int(c) for c in colour), thickness=FAN_THICKNESS,
                thickness_units="screen"))
    return nodes
