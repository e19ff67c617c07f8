"""Time-series plots in the viser GUI panel: one uPlot chart per group of viewer.series,
every run's curves overlaid, a cursor at the time shown, the paper's fits dotted.

Why uPlot and not Plotly: uPlot draws on a 2D canvas from typed arrays (viser sends them
as binary float64), a chart of a few thousand points redraws in about a millisecond even
in a software-rendered headless browser, and viser ships it. Plotly is a 3.5 MB script
that builds SVG per update through the plotly Python package (not a dependency here) and
re-lays-out the whole figure on every change: at 30 cursor moves a second it would be the
slowest part of the page.

The playback cursor is a vertical line the page draws itself over each chart: viser
offers no call to move uPlot's cursor, and re-sending a chart's data to move a line
redraws the whole chart (all its curves, axes and grid) 30 times a second, the panel's
largest cost per frame in a software-rendered browser. So the charts' data go to the
browser once, and per frame only the time does: a tiny HTML element of the panel carries
it (`data-quadfmu-time`), and CURSOR_JS, sent once with viser's RunJavascriptMessage,
places a 1.5 px line at that time on every chart (uPlot's valToPos, so a zoomed chart
keeps its line right) once per painted frame, and nothing when the time has not changed;
the line is a layer of its own moved by a transform, so the chart under it is not
painted again.
The exported page runs the same script against its static plots (viewer.export_page),
its time set by the recording itself (`window.__quadfmuTime`). Where this viser cannot
run the script, the cursor falls back to a series of its own on a [0, 1] scale, drawn by
inserting t twice into the x data and re-sent every frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import viser

from quadfmu.model import paper

from .series import GROUPS, SETPOINTS, Group, hex_colour, run_colour
from .trajectory import Trajectory, paper_case

# Samples per chart at most: the GUI panel's charts are ~300 px wide, so 1500 points are
# several per pixel column and a thinned run looks the same as the whole one.
MAX_POINTS = 1500
CURSOR_COLOUR = "#222222"

# The page's cursor: a line at the time shown on every uPlot chart of the panel
# (window.__viserTestpoints.uplots: viser registers each chart there) and on every static
# plot of an exported page (.quadfmu-plot[data-t0]: its axes' time range t0..t1 spans the
# fractions x0..x1 of its width). The time is window.__quadfmuTime where a recording sets
# it, else the panel's [data-quadfmu-time] element. Each line keeps the time it shows in
# data-t and its position (px from the plot's left) in data-x. Checked once per animation
# frame; the lines move only when the time changes.
CURSOR_JS = """(() => {
  if (window.__quadfmuCursor) return;
  const state = window.__quadfmuCursor = {key: null};
  // A layer of its own, moved by a transform: the chart under it is not painted again.
  const style = "position:absolute;top:0;bottom:0;left:0;width:0;pointer-events:none;" +
                "z-index:5;will-change:transform;border-left:1.5px solid CURSOR";
  const lineIn = (parent) => {
    let line = parent.querySelector(":scope > .quadfmu-cursor");
    if (!line) {
      line = document.createElement("div");
      line.className = "quadfmu-cursor";
      line.style.cssText = style;
      parent.appendChild(line);
    }
    return line;
  };
  const place = (line, x, width, t) => {
    const shown = Number.isFinite(x) && x >= -0.5 && x <= width + 0.5;
    line.style.display = shown ? "" : "none";
    if (shown) {
      line.style.transform = "translateX(" + x.toFixed(1) + "px)";
      line.dataset.x = x.toFixed(1);
    }
    line.dataset.t = String(t);
  };
  const now = () => {
    if (typeof window.__quadfmuTime === "number") return window.__quadfmuTime;
    const el = document.querySelector("[data-quadfmu-time]");
    return el ? parseFloat(el.getAttribute("data-quadfmu-time")) : NaN;
  };
  const frame = () => {
    const t = now();
    const charts = Object.values(window.__viserTestpoints?.uplots || {});
    const plots = document.querySelectorAll(".quadfmu-plot[data-t0]");
    const key = t + "|" + charts.map(c => c.chart.over?.clientWidth + ":" +
      c.chart.scales.x?.min + ":" + c.chart.scales.x?.max).join(",") + "|" + plots.length;
    if (key !== state.key) {
      state.key = key;
      for (const {chart} of charts) {
        if (!chart.over) continue;
        place(lineIn(chart.over), chart.valToPos(t, "x"), chart.over.clientWidth, t);
      }
      for (const plot of plots) {
        const d = plot.dataset, width = plot.clientWidth;
        const f = (t - +d.t0) / (+d.t1 - +d.t0);
        const x = (+d.x0 + f * (+d.x1 - +d.x0)) * width;
        const line = lineIn(plot);
        line.style.top = (+d.y0 * plot.clientHeight).toFixed(1) + "px";
        line.style.bottom = ((1 - +d.y1) * plot.clientHeight).toFixed(1) + "px";
        place(line, f >= 0 && f <= 1 ? x : NaN, width, t);
      }
    }
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
})();""".replace("CURSOR", CURSOR_COLOUR)


def run_cursor_script(server: viser.ViserServer) -> bool:
    """Sends CURSOR_JS to every browser, now and on connecting (viser keeps the message
    for new clients); False where this viser has no RunJavascriptMessage (a private part
    of viser 1.x, also what its Plotly panels are set up with)."""
    try:
        from viser import _messages

        server._websock_server.queue_message(_messages.RunJavascriptMessage(source=CURSOR_JS))
    except (ImportError, AttributeError, TypeError):
        return False
    return True


def time_html(t: float | None) -> str:
    """The panel's element that tells CURSOR_JS the time shown, s."""
    value = "NaN" if t is None else repr(float(t))
    return f'<span data-quadfmu-time="{value}"></span>'


FIT_COLOUR = "#000000"
# Dash patterns (px on, px off) of a compared run's components, the first solid.
DASHES = ((), (6, 3), (2, 2), (8, 3, 2, 3))
CHART_HEIGHT = 190  # px


@dataclass
class _Chart:
    group: Group
    handle: viser.GuiUplotHandle
    x: np.ndarray  # the time grid, s
    ys: list[np.ndarray]  # one per series but the cursor, in the plot's unit


def thinned_grid(runs: Sequence[Trajectory], limit: int = MAX_POINTS) -> np.ndarray:
    """One time grid for overlaid runs: every run's samples, thinned evenly to `limit`."""
    x = np.unique(np.concatenate([r.time for r in runs]))
    if len(x) > limit:
        x = x[np.unique(np.linspace(0, len(x) - 1, limit).round().astype(int))]
    return x


def on_grid(run: Trajectory, name: str, x: np.ndarray) -> np.ndarray:
    """A run's output on the grid x, NaN outside the run (linear between its samples)."""
    values = np.interp(x, run.time, run[name])
    values[(x < run.time[0]) | (x > run.time[-1])] = np.nan
    return values


def fits_of(run: Trajectory) -> dict[str, paper.Fit]:
    """The paper's fits of the run's Table 1 case, by output name."""
    case = paper_case(run)
    return {f.variable: f for f in paper.FITS.values() if f.case == case}


@dataclass(frozen=True)
class Curve:
    """One run's curve of one group's output, as every chart draws it."""
    run: Trajectory
    j: int                       # the output's place in its group (its dash when compared)
    name: str
    colour: tuple[int, int, int]  # the run's when runs are compared, else the output's
    label: str
    fit: paper.Fit | None        # the paper's fit of that output, where it has one


def group_curves(group: Group, runs: Sequence[Trajectory], labels: Sequence[str]):
    """The curves of a group over the runs, in legend order (the live charts and the
    exported page draw the same curves)."""
    many = len(runs) > 1
    for k, run in enumerate(runs):
        fits = fits_of(run)
        for j, name in enumerate(group.names):
            if name in run:
                yield Curve(run, j, name, run_colour(k) if many else group.colour(j),
                            f"{labels[k]} {group.labels[j]}" if many else group.labels[j],
                            fits.get(name))


class Plots:
    """The charts of runs (played back) or of a live flight (scrolling), in a GUI folder.

    `set_time(t)` moves the cursor; `set_runs(runs)` replaces the curves (the live flight's
    window of the last seconds)."""

    def __init__(self, server: viser.ViserServer, runs: Sequence[Trajectory], *,
                 cursor: bool = True, setpoints: bool = False) -> None:
        self.server = server
        self.cursor = cursor
        self.setpoints = setpoints
        # The page draws the cursor (CURSOR_JS) where viser can run it; else the charts
        # carry it as a series (the fallback in the module docstring).
        self.page_cursor = cursor and run_cursor_script(server)
        self.labels = [r.label or f"run {k + 1}" for k, r in enumerate(runs)]
        names = set().union(*(r.values for r in runs))
        self.charts: dict[str, _Chart] = {}
        x = thinned_grid(runs)
        with server.gui.add_folder("Plots"):
            self.time = server.gui.add_html(time_html(None)) if self.page_cursor else None
            for group in GROUPS:
                if not group.present(names):
                    continue
                series, ys = self._series(group, runs, x)
                handle = server.gui.add_uplot(
                    self._data(x, ys, None),
                    tuple(series),
                    title=f"{group.title}",
                    scales=self._scales(group),
                    axes=self._axes(group),
                    legend={"show": True, "live": False},
                    cursor={"show": False},
                    height=CHART_HEIGHT,
                    aspect=1.6,
                )
                self.charts[group.key] = _Chart(group, handle, x, ys)
        self._time: float | None = None

    @property
    def series_cursor(self) -> bool:
        """The cursor is a series of the charts' data (the fallback), re-sent per move."""
        return self.cursor and not self.page_cursor

    # -- building ---------------------------------------------------------------------------
    def _series(self, group: Group, runs: Sequence[Trajectory], x: np.ndarray):
        """uPlot series (time first, the fallback's cursor last) and the y arrays between."""
        series: list[dict] = [{"label": "t [s]"}]
        ys: list[np.ndarray] = []
        many = len(runs) > 1
        for c in group_curves(group, runs, self.labels):
            run, j, name, colour, label = c.run, c.j, c.name, c.colour, c.label
            entry = {"label": f"{label} [{group.unit_of(name)}]",
                     "stroke": hex_colour(colour), "width": 1.5,
                     "scale": "right" if name in group.right else "y",
                     "points": {"show": False}}
            if many and DASHES[j % len(DASHES)]:
                entry["dash"] = list(DASHES[j % len(DASHES)])
            series.append(entry)
            ys.append(group.to_unit(on_grid(run, name, x)))
            if self.setpoints and name in SETPOINTS:
                series.append({"label": f"{label} setpoint", "stroke": hex_colour(colour),
                               "width": 1.0, "dash": [4, 4], "scale": "y",
                               "points": {"show": False}})
                sp = SETPOINTS[name]
                ys.append(group.to_unit(on_grid(run, sp, x)) if sp in run
                          else np.full(len(x), np.nan))
            if c.fit is not None:
                series.append({"label": f"Fig. {c.fit.figure} fit",
                               "stroke": FIT_COLOUR, "width": 1.5, "dash": [1, 3],
                               "scale": "y", "points": {"show": False}})
                ys.append(paper.evaluate(c.fit, x))
        if self.series_cursor:
            series.append({"label": "now", "stroke": CURSOR_COLOUR, "width": 1.5,
                           "scale": "cursor", "points": {"show": False}, "show": True})
        return series, ys

    def _scales(self, group: Group) -> dict:
        scales = {"x": {"time": False}, "y": {}}
        if self.series_cursor:
            scales["cursor"] = {"range": [0.0, 1.0]}
        if group.right:
            scales["right"] = {}
        return scales

    @staticmethod
    def _axes(group: Group) -> tuple:
        axes = [{"label": "t [s]", "size": 32}, {"scale": "y", "label": group.unit, "size": 52}]
        if group.right:
            axes.append({"scale": "right", "side": 1, "label": group.right_unit, "size": 64,
                         "grid": {"show": False}})
        return tuple(axes)

    def _data(self, x: np.ndarray, ys: list[np.ndarray], t: float | None) -> tuple:
        """The chart's arrays, with the fallback's cursor at t (None: off the chart)."""
        if not self.series_cursor:
            return (x, *ys)
        if t is None or not x[0] <= t <= x[-1]:
            return (x, *ys, np.full(len(x), np.nan))
        j = int(np.searchsorted(x, t))
        xs = np.insert(x, j, [t, t])
        out = [xs]
        for y in ys:
            at = np.interp(t, x, y) if np.isfinite(y).any() else np.nan
            out.append(np.insert(y, j, [at, at]))
        cursor = np.full(len(xs), np.nan)
        cursor[j], cursor[j + 1] = 0.0, 1.0
        out.append(cursor)
        return tuple(out)

    # -- updates ----------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Moves the cursor of every chart to t, s: one small message (the page draws the
        lines), or, in the fallback, every chart's data again."""
        if t == self._time:
            return
        self._time = t
        if self.time is not None:
            self.time.content = time_html(t)
        elif self.series_cursor:
            for chart in self.charts.values():
                chart.handle.data = self._data(chart.x, chart.ys, t)

    def set_runs(self, runs: Sequence[Trajectory]) -> None:
        """New curves of the same runs and groups (the live window as it scrolls)."""
        x = thinned_grid(runs)
        for chart in self.charts.values():
            _, ys = self._series(chart.group, runs, x)
            chart.x, chart.ys = x, ys
            chart.handle.data = self._data(x, ys, self._time)
