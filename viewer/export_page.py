"""What an exported page shows beside viser's scene recording, which holds the 3D scene
only (viser serializes no GUI panel): a fixed overlay with the legend of compared runs,
the colour bar of a sweep, and static plots of every group (viewer.series) drawn by
matplotlib as inline SVG, the paper's fits dotted. The plots have a playback cursor, the
live viewer's script (viewer.plots.CURSOR_JS) drawing a line on each: every plot carries
where its axes are in the picture and the time they span (data-x0/x1, data-y0/y1 as
fractions of its width and height, data-t0/t1), and the recording sets the time of each
frame it plays (`window.__quadfmuTime`, app.export_runs), so the line follows the file
player's own clock, its pauses and its scrubbing.
"""

from __future__ import annotations

import html
import io

import numpy as np

from quadfmu.model import paper
from quadfmu.report.plots import new_figure

from .plots import CURSOR_JS, group_curves
from .series import GROUPS, hex_colour
from .trajectory import Trajectory

# Top right, above viser's playback bar (the bottom 72 px), scrolling when it is taller.
OVERLAY_STYLE = (
    "position:fixed;right:8px;top:8px;width:340px;max-height:calc(100vh - 72px);overflow-y:auto;"
    "background:rgba(255,255,255,0.92);border-radius:6px;padding:8px;z-index:1000;"
    "font-family:sans-serif;font-size:13px;box-shadow:0 1px 4px rgba(0,0,0,0.3)"
)


def with_overlay(page: str, overlay: str) -> str:
    """The page with `overlay` (HTML) in a fixed box at the top right."""
    box = f'<div id="quadfmu-overlay" style="{OVERLAY_STYLE}">{overlay}</div>'
    head, sep, tail = page.rpartition("</body>")
    if not sep:
        return page + box
    return head + box + sep + tail


def _legend(labels: list[str], colours) -> str:
    rows = [f'<div><span style="color:{hex_colour(c)}">■■</span> {html.escape(label)}</div>'
            for label, c in zip(labels, colours, strict=True)]
    return '<div class="quadfmu-legend">' + "".join(rows) + "</div>"


def group_svg(group, runs: list[Trajectory], labels: list[str]) -> tuple[str, dict]:
    """One group's curves of every run as an SVG element, and where its axes are: x0, x1
    (left, right) and y0, y1 (top, bottom) as fractions of the picture's width and height
    from its top left, and the time t0..t1 they span."""
    figure = new_figure(3.3, 1.9)
    ax = figure.add_subplot()
    right = ax.twinx() if group.right and any(n in r for r in runs for n in group.right) \
        else None
    many = len(runs) > 1
    for c in group_curves(group, runs, labels):
        axis = right if c.name in group.right and right is not None else ax
        style = ("-", "--", ":", "-.")[c.j % 4] if many else "-"
        axis.plot(c.run.time, group.to_unit(c.run[c.name]), style,
                  color=np.array(c.colour) / 255, lw=1.0, label=c.label)
        if c.fit is not None:
            ax.plot(c.run.time, paper.evaluate(c.fit, c.run.time), ":", color="k", lw=1.2,
                    label=f"Fig. {c.fit.figure} fit")
    ax.set_title(group.title, fontsize=8)
    ax.set_xlabel("t [s]", fontsize=7)
    ax.set_ylabel(group.unit, fontsize=7)
    ax.tick_params(labelsize=6)
    if right is not None:
        right.set_ylabel(group.right_unit, fontsize=7)
        right.tick_params(labelsize=6)
    handles, names = ax.get_legend_handles_labels()
    if right is not None:
        more = right.get_legend_handles_labels()
        handles, names = handles + more[0], names + more[1]
    ax.legend(handles, names, fontsize=5, ncols=2, loc="best")
    out = io.StringIO()
    figure.savefig(out, format="svg")  # lays the figure out: the axes' place is final
    svg = out.getvalue()
    box = ax.get_position()  # figure fractions from the bottom left
    t0, t1 = ax.get_xlim()
    extent = {"x0": box.x0, "x1": box.x1, "y0": 1.0 - box.y1, "y1": 1.0 - box.y0,
              "t0": t0, "t1": t1}
    return svg[svg.index("<svg"):], extent


def runs_overlay(runs: list[Trajectory], scene) -> str:
    """Legend (for several runs) and the plots of every group the runs have."""
    parts = []
    if len(runs) > 1:
        parts.append(_legend(scene.labels, scene.colours))
    names = set().union(*(r.values for r in runs))
    for group in GROUPS:
        if group.present(names):
            svg, extent = group_svg(group, runs, scene.labels)
            # The SVG fills the box's width and sets its height: the fractions of the box
            # are those of the picture.
            svg = svg.replace("<svg ", '<svg style="display:block;width:100%;height:auto" ', 1)
            data = " ".join(f'data-{k}="{v:.6g}"' for k, v in extent.items())
            parts.append(f'<div class="quadfmu-plot" data-group="{group.key}" {data} '
                         f'style="position:relative">{svg}</div>')
    parts.append(f"<script>{CURSOR_JS}</script>")
    return "".join(parts)


def fan_overlay(fan) -> str:
    return f"<div><b>{html.escape(fan.label)}</b></div>{fan.colour_bar_html()}"
