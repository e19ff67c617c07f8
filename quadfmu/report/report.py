"""The paper's results section, reproduced: Table 1's four cases, Figures 5-14, and a report
comparing the simulated curves with the paper's polynomial fits.

`write_report(out_dir)` runs the cases and writes into `out_dir`:

    fig05_U1.png ... fig14_psi.png   one curve per case in the paper's line styles (solid,
                                     medium dashed, short dashed, dash-dotted), the paper's
                                     fit dotted where it gives one
    figures.json                     what each figure holds, read back from its lines
    report.md, report.html           the table of simulated values against the fits at
                                     t = 1..5 s, relative differences and verdicts

Angles are compared and drawn in degrees, as the paper prints them.
"""

from __future__ import annotations

import html
import json
import math
import os
import secrets
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadfmu.files import FileWriteError, make_directory, write_text_atomically
from quadfmu.fmu.result import Result
from quadfmu.fmu.simulation import simulate
from quadfmu.model import paper
from quadfmu.report.plots import display_values, new_figure, save_png

STOP_TIME = 5.0  # s, the span of the paper's figures
STEP = 0.01  # s, communication step: t = 1..5 s are communication points
REPORT_TIMES = (1.0, 2.0, 3.0, 4.0, 5.0)  # s


@dataclass(frozen=True)
class LineStyle:
    name: str  # as the paper's captions say it
    spec: object  # matplotlib linestyle


# The captions of Figs. 5-14: "Solid, medium dashed, short dashed and dash-dotted curves
# represent case 1, 2, 3 and 4"; "Dotted curve represents polynomial approximation".
CASE_STYLES = {
    1: LineStyle("solid", "-"),
    2: LineStyle("medium dashed", (0, (6.0, 3.0))),
    3: LineStyle("short dashed", (0, (2.0, 2.0))),
    4: LineStyle("dash-dotted", "-."),
}
FIT_STYLE = LineStyle("dotted", ":")
FIT_COLOR = "tab:red"

# Where cases coincide (all four U1 curves at m·g, three flat lines at 0) one line hides the
# others: each case also carries open markers of its own shape, MARKER_EVERY points apart
# and staggered by case, so that every case drawn is seen, and the legend says which
# coincide. Curves closer than COINCIDE of the axis height (about a line width) coincide.
CASE_MARKERS = {1: "o", 2: "s", 3: "^", 4: "D"}
MARKER_EVERY = 50
COINCIDE = 0.005

_SYMBOLS = {"phi": r"$\phi$", "theta": r"$\theta$", "psi": r"$\psi$", "X": "$X_E$",
            "Y": "$Y_E$", "Z": "$Z_E$", "U1": "$U_1$", "U2": "$U_2$", "U3": "$U_3$",
            "U4": "$U_4$"}
_DISPLAY_UNITS = {"phi": "deg", "theta": "deg", "psi": "deg", "X": "m", "Y": "m", "Z": "m",
                  "U1": "N", "U2": "N·m", "U3": "N·m", "U4": "N·m"}


@dataclass(frozen=True)
class FitRow:
    """One comparison of a simulated value with the paper's fit."""

    figure: int
    variable: str
    case: int
    unit: str
    t: float
    simulated: float  # in the fit's unit
    fit: float
    relative: float  # (simulated - fit) / fit
    in_window: bool
    tolerance: float

    @property
    def within_tolerance(self) -> bool | None:
        """True or False inside the fit's window; None outside it (not held to the fit)."""
        if not self.in_window:
            return None
        return abs(self.relative) <= self.tolerance


@dataclass(frozen=True)
class Report:
    directory: Path
    figures: list[Path]
    markdown: Path
    html: Path
    metadata: Path
    rows: list[FitRow]

    @property
    def all_within_tolerance(self) -> bool:
        return all(r.within_tolerance for r in self.rows if r.in_window)


def run_cases(*, parameter_set=None, formulation=None, fmu=None,
              progress: Callable[[str], None] | None = None) -> dict[int, Result]:
    """Table 1's four cases, 0 to 5 s at a 0.01 s communication step."""
    results = {}
    for case, rpm in paper.CASES.items():
        if progress:
            progress(f"simulating case {case} of {len(paper.CASES)}: "
                     + " ".join(f"{n:g}" for n in rpm) + " rpm")
        results[case] = simulate(rpm, stop_time=STOP_TIME, step=STEP,
                                 parameter_set=parameter_set, formulation=formulation, fmu=fmu)
    return results


def fit_rows(results: Mapping[int, Result]) -> list[FitRow]:
    """Every published fit at t = 1..5 s against the simulated curve of its case."""
    rows = []
    for number, fit in sorted(paper.FITS.items()):
        result = results[fit.case]
        for t in REPORT_TIMES:
            simulated_si = result.at(t)[fit.variable]
            simulated = float(paper.to_fit_unit(fit, simulated_si))
            expected = float(paper.evaluate(fit, t))
            rows.append(FitRow(
                figure=number, variable=fit.variable, case=fit.case, unit=fit.unit, t=t,
                simulated=simulated, fit=expected,
                relative=float(paper.relative_difference(fit, t, simulated_si)),
                in_window=bool(paper.in_window(fit, t)), tolerance=fit.tolerance,
            ))
    return rows


def paper_figure(number: int, results: Mapping[int, Result]):
    """Figure `number` (5..14): the variable of each case, and the fit where there is one."""
    captions = {n: (var, caption) for n, var, caption in paper.FIGURES}
    if number not in captions:
        raise ValueError(f"the paper's results are Figures 5 to 14, not {number}")
    variable, caption = captions[number]
    unit = _DISPLAY_UNITS[variable]
    figure = new_figure()
    ax = figure.subplots()
    for case, style in CASE_STYLES.items():
        result = results[case]
        offset = (case - 1) * MARKER_EVERY // len(CASE_STYLES)
        (line,) = ax.plot(result.time, display_values(result, variable), color="black",
                          linestyle=style.spec, linewidth=1.3,
                          marker=CASE_MARKERS[case], markersize=4, markerfacecolor="none",
                          markevery=(offset, MARKER_EVERY),
                          label=f"case {case} ({style.name})")
        line.set_gid(f"case{case}")
    fit = paper.FITS.get(number)
    if fit is not None:
        t = np.linspace(0.0, STOP_TIME, 201)
        (line,) = ax.plot(t, paper.evaluate(fit, t), color=FIT_COLOR,
                          linestyle=FIT_STYLE.spec, linewidth=2.0,
                          label=f"fit, case {fit.case} ({FIT_STYLE.name})")
        line.set_gid("fit")
    _readable_limits(ax)
    ax.set_xlim(0.0, STOP_TIME)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{_SYMBOLS.get(variable, variable)} [{unit}]")
    ax.set_title(f"Figure {number}. {caption[0].upper()}{caption[1:]}")
    ax.grid(True, alpha=0.3)
    groups = coinciding_cases(ax)
    note = "; ".join(f"cases {_and(g)} coincide" for g in groups) or None
    ax.legend(loc="best", fontsize="small", title=note, title_fontsize="small")
    return figure


def coinciding_cases(ax) -> list[list[int]]:
    """The groups of two or more cases whose curves in ax lie within COINCIDE of the axis
    height of each other everywhere, so that one line covers the others."""
    curves = {int(line.get_gid()[4:]): np.asarray(line.get_ydata(), dtype=float)
              for line in ax.get_lines() if str(line.get_gid()).startswith("case")}
    low, high = ax.get_ylim()
    close = COINCIDE * (high - low)
    groups: list[list[int]] = []
    for case, y in curves.items():
        for group in groups:
            if np.max(np.abs(y - curves[group[0]])) <= close:
                group.append(case)
                break
        else:
            groups.append([case])
    return [g for g in groups if len(g) > 1]


def _and(numbers: list[int]) -> str:
    words = [str(n) for n in numbers]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _readable_limits(ax) -> None:
    """Plain tick labels; curves that differ by a few parts in a million (U1 of the four
    cases: the paper's Fig. 5 shows one level, m·g) get y-limits of ±1 % around them
    instead of an axis spanning the rounding."""
    ax.ticklabel_format(axis="y", useOffset=False)
    ys = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in ax.get_lines()])
    lo, hi = float(ys.min()), float(ys.max())
    magnitude = max(abs(lo), abs(hi))
    if magnitude > 0 and hi - lo < 1e-4 * magnitude:
        ax.set_ylim(lo - 0.01 * magnitude, hi + 0.01 * magnitude)


def figure_file(number: int) -> str:
    variable = {n: var for n, var, _ in paper.FIGURES}[number]
    return f"fig{number:02d}_{variable}.png"


def describe_figure(number: int, figure) -> dict:
    """What the figure holds, read from its lines (for figures.json and tests)."""
    ax = figure.axes[0]
    curves = []
    for line in ax.get_lines():
        gid = line.get_gid()
        x, y = line.get_xdata(), line.get_ydata()
        style = FIT_STYLE if gid == "fit" else CASE_STYLES[int(gid[4:])]
        curves.append({
            "id": gid,
            "label": line.get_label(),
            "style": style.name,
            "linestyle": line.get_linestyle(),
            "dashes": _dashes(style.spec),
            "points": int(len(x)),
            "marker": line.get_marker() if gid != "fit" else None,
            "t_end": float(x[-1]),
            "y_end": float(y[-1]),
        })
    return {"figure": number, "file": figure_file(number), "title": ax.get_title(),
            "ylabel": ax.get_ylabel(), "curves": curves, "coincide": coinciding_cases(ax)}


def _dashes(spec) -> list[float] | str:
    return list(spec[1]) if isinstance(spec, tuple) else spec


def write_report(out_dir: str | Path, *, parameter_set=None, formulation=None, fmu=None,
                 progress: Callable[[str], None] | None = None) -> Report:
    """Runs the four cases and writes figures, figures.json, report.md and report.html.

    All of it is written into a temporary folder beside out_dir first and moved there when
    complete, so that an interrupted or failed run leaves out_dir as it was: a new out_dir
    appears whole (one rename); into an existing one the files move one by one, the two
    reports last, and other files in it are kept."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} exists and is not a directory")
    make_directory(out.parent)
    # Made with the umask's mode (not mkdtemp's 0700): it becomes out_dir.
    partial = out.parent / f".{out.name}.{os.getpid()}.{secrets.token_hex(4)}.partial"
    try:
        partial.mkdir()
    except OSError as exc:
        raise FileWriteError(out, exc) from exc
    try:
        written = _write_report_files(partial, parameter_set=parameter_set,
                                      formulation=formulation, fmu=fmu, progress=progress)
        _move_into(partial, out, last=("report.md", "report.html"))
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    figures, markdown, page, metadata, rows = written
    return Report(out, [out / f.name for f in figures], out / markdown.name, out / page.name,
                  out / metadata.name, rows)


def _move_into(folder: Path, out: Path, *, last: tuple[str, ...]) -> None:
    """The files of folder moved to out: by renaming folder when out is missing or empty,
    else file by file (os.replace), the names in `last` after the others."""
    try:
        os.rename(folder, out)  # an empty directory is replaced too (POSIX rename)
        return
    except OSError:
        if not out.is_dir():
            raise
    for f in sorted(folder.iterdir(), key=lambda f: (f.name in last, f.name)):
        os.replace(f, out / f.name)


def _write_report_files(out: Path, *, parameter_set, formulation, fmu, progress):
    results = run_cases(parameter_set=parameter_set, formulation=formulation, fmu=fmu,
                        progress=progress)
    rows = fit_rows(results)

    figures, described = [], []
    for number, _, _ in paper.FIGURES:
        if progress:
            progress(f"drawing Figure {number} ({figure_file(number)})")
        figure = paper_figure(number, results)
        figures.append(save_png(figure, out / figure_file(number)))
        described.append(describe_figure(number, figure))
    metadata = out / "figures.json"
    write_text_atomically(metadata, json.dumps({"figures": described}, indent=2) + "\n")

    context = _context(results)
    markdown = out / "report.md"
    write_text_atomically(markdown, render_markdown(rows, context))
    page = out / "report.html"
    write_text_atomically(page, render_html(rows, context))
    return figures, markdown, page, metadata, rows


# ---- rendering --------------------------------------------------------------------------


def _context(results: Mapping[int, Result]) -> dict:
    first = results[1]
    return {
        "fmu": first.fmu,
        "parameter_set": first.parameter_set or "FMU defaults (the paper set)",
        "parameters": first.parameters,
        "units": _parameter_units(),
        "formulation": first.settings["formulation"],
        "step": first.settings["step"],
        "stop_time": first.settings["stop_time"],
        "cases": {case: r.settings["input"] for case, r in results.items()},
    }


def _parameter_units() -> dict[str, str]:
    from quadfmu.model.parameters import fmu_parameters

    return {name: row.get("unit", "") for name, row in fmu_parameters().items()}


def _number(x: float) -> str:
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    return f"{x:.5g}" if 1e-3 <= abs(x) < 1e5 else f"{x:.4e}"


def _verdict(row: FitRow) -> str:
    if row.within_tolerance is None:
        lo, hi = paper.FITS[row.figure].window
        return f"not compared: t is outside the fit's {lo:g}-{hi:g} s window"
    mark = "within" if row.within_tolerance else "OUTSIDE"
    return f"{mark} {row.tolerance:.0%}"


def _table(rows: list[FitRow]) -> tuple[list[str], list[list[str]]]:
    header = ["Fig.", "variable", "case", "t [s]", "simulated", "fit", "unit",
              "relative difference", "verdict"]
    body = [[str(r.figure), r.variable, str(r.case), f"{r.t:g}", _number(r.simulated),
             _number(r.fit), r.unit, f"{r.relative:+.2%}", _verdict(r)] for r in rows]
    return header, body


def _summary(rows: list[FitRow]) -> str:
    held = [r for r in rows if r.in_window]
    failed = [r for r in held if not r.within_tolerance]
    worst = max(held, key=lambda r: abs(r.relative) / r.tolerance)
    text = (f"{len(held) - len(failed)} of {len(held)} comparisons inside the tolerance "
            f"windows are within tolerance (angles 5 % for 2-5 s, X and Y 10 % for 3-5 s). "
            f"Largest: Fig. {worst.figure} ({worst.variable}) at t = {worst.t:g} s, "
            f"{worst.relative:+.2%}.")
    if failed:
        text += " Outside tolerance: " + ", ".join(
            f"Fig. {r.figure} at {r.t:g} s ({r.relative:+.2%})" for r in failed) + "."
    return text


def _intro(context: dict) -> list[str]:
    fmu = context["fmu"]
    return [
        "The four cases of Table 1 of Benić, Piljek and Kotarski (2016), simulated with "
        "the Quadcopter FMU, against the polynomial fits the paper prints for Figs. 8, 9, "
        "11, 12 and 14. Relative difference = (simulated - fit) / fit; angles in degrees.",
        f"FMU {fmu.model_name} {fmu.guid} ({fmu.path}); parameter set: "
        f"{context['parameter_set']}; formulation: {context['formulation']}; "
        f"communication step {context['step']:g} s to {context['stop_time']:g} s, internal "
        f"RK4 step {context['parameters']['internal_step']:g} s.",
    ]


def render_markdown(rows: list[FitRow], context: dict) -> str:
    header, body = _table(rows)
    lines = ["# The paper's four cases against its curve fits", ""]
    for paragraph in _intro(context):
        lines += [paragraph, ""]
    lines += ["## Simulated values and the paper's fits", "", _summary(rows), ""]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "|".join("---:" if i in (3, 4, 5, 7) else "---"
                               for i in range(len(header))) + "|")
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    lines += ["", "## Cases", ""]
    lines += [f"- case {c} ({CASE_STYLES[c].name}): {text}" for c, text in
              context["cases"].items()]
    lines += ["", "## Figures", ""]
    for number, _, caption in paper.FIGURES:
        lines += [f"![Figure {number}: {caption}]({figure_file(number)})", ""]
    lines += ["## Parameters", "", "| name | value | unit |", "|---|---:|---|"]
    for name, value in context["parameters"].items():
        lines.append(f"| {name} | {value!r} | {context['units'].get(name, '')} |")
    return "\n".join(lines) + "\n"


def render_html(rows: list[FitRow], context: dict) -> str:
    e = html.escape
    header, body = _table(rows)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>quadfmu: the paper's four cases against its curve fits</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2em .5em}"
        "td.num{text-align:right}tr.fail{background:#fdd}tr.pass{background:#efe}"
        "img{max-width:100%}</style></head><body>",
        "<h1>The paper's four cases against its curve fits</h1>",
    ]
    parts += [f"<p>{e(p)}</p>" for p in _intro(context)]
    parts += ["<h2>Simulated values and the paper's fits</h2>", f"<p>{e(_summary(rows))}</p>",
              "<table><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in header)
              + "</tr></thead><tbody>"]
    for row, cells in zip(rows, body, strict=True):
        state = {True: "pass", False: "fail", None: "free"}[row.within_tolerance]
        tds = "".join(
            f'<td class="num">{e(c)}</td>' if i in (3, 4, 5, 7) else f"<td>{e(c)}</td>"
            for i, c in enumerate(cells))
        parts.append(f'<tr class="{state}">{tds}</tr>')
    parts += ["</tbody></table>", "<h2>Cases</h2>", "<ul>"]
    parts += [f"<li>case {c} ({e(CASE_STYLES[c].name)}): {e(text)}</li>"
              for c, text in context["cases"].items()]
    parts += ["</ul>", "<h2>Figures</h2>"]
    for number, _, caption in paper.FIGURES:
        parts.append(f'<figure><img src="{e(figure_file(number))}" alt="Figure {number}: '
                     f'{e(caption)}"><figcaption>Figure {number}: {e(caption)}</figcaption>'
                     "</figure>")
    parts += ["<h2>Parameters</h2>", "<table><tr><th>name</th><th>value</th><th>unit</th></tr>"]
    for name, value in context["parameters"].items():
        parts.append(f'<tr><td>{e(name)}</td><td class="num">{e(repr(value))}</td>'
                     f"<td>{e(context['units'].get(name, ''))}</td></tr>")
    parts += ["</table>", "</body></html>"]
    return "\n".join(parts) + "\n"
