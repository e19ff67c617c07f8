"""`quadfmu paper --out DIR`, the project's main job: Figures 5-14 in the paper's styles
and a report whose table agrees with the published fits within issue 2's tolerances."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from html.parser import HTMLParser

import numpy as np
import pytest

from quadfmu.model import paper
from quadfmu.report.report import CASE_STYLES, FIT_STYLE, figure_file, paper_figure, run_cases

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FIGURES = [number for number, _, _ in paper.FIGURES]


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    """The directory `quadfmu paper --out` writes, run once as a user would."""
    out = tmp_path_factory.mktemp("paper") / "out"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run = subprocess.run([sys.executable, "-m", "quadfmu", "paper", "--out", str(out)],
                         capture_output=True, text=True, timeout=600, cwd=out.parent)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert run.returncode == 0, run.stderr
    assert "18 of 18 comparisons" in run.stdout
    assert "simulating case 4 of 4" in run.stderr  # progress is shown
    # The main job should take seconds; a minute means something is badly wrong. Counted
    # in CPU seconds of the run, not wall clock, which a busy machine stretches many-fold.
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    assert cpu < 60
    return out


@pytest.fixture(scope="module")
def results():
    return run_cases()


def _markdown_rows(report_dir) -> list[dict]:
    lines = (report_dir / "report.md").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| Fig."))
    header = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append(dict(zip(header, (c.strip() for c in line.strip("|").split("|")),
                             strict=True)))
    return rows


def test_paper_command_writes_figures_5_to_14_and_the_report(report_dir):
    for number in FIGURES:
        data = (report_dir / figure_file(number)).read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 10_000, number
    assert (report_dir / "report.md").stat().st_size > 1000
    assert (report_dir / "report.html").stat().st_size > 1000
    assert not list(report_dir.glob("*.part"))


def test_report_table_agrees_with_the_fits_within_issue_2s_tolerances(report_dir):
    rows = _markdown_rows(report_dir)
    assert len(rows) == 5 * len(paper.FITS)  # t = 1..5 s for each published fit
    held = 0
    for row in rows:
        fit = paper.FITS[int(row["Fig."])]
        t = float(row["t [s]"])
        simulated = float(row["simulated"])
        # The table's fit column is the paper's polynomial (printed to 5 digits).
        assert float(row["fit"]) == pytest.approx(float(paper.evaluate(fit, t)), rel=1e-4)
        relative = (simulated - float(paper.evaluate(fit, t))) / float(paper.evaluate(fit, t))
        # The printed relative difference is the one recomputed here from the printed
        # values: each rounding (5 significant digits of simulated, 2 decimals of the
        # percentage) moves it by up to 0.005 percentage points.
        assert float(row["relative difference"].rstrip("%")) == pytest.approx(
            100 * relative, abs=0.011)
        window = fit.window[0] <= t <= fit.window[1]
        if window:
            held += 1
            # Issue 2: angles within 5 % for 2-5 s, X and Y within 10 % for 3-5 s.
            tolerance = 0.05 if fit.unit == "deg" else 0.10
            assert abs(relative) <= tolerance, row
            assert row["verdict"].startswith("within")
        else:
            lo, hi = fit.window
            assert row["verdict"] == f"not compared: t is outside the fit's {lo:g}-{hi:g} s window"
    assert held == 18


def test_figures_hold_four_cases_in_the_papers_styles_and_the_fit_dotted(results):
    for number in FIGURES:
        figure = paper_figure(number, results)
        lines = figure.axes[0].get_lines()
        by_id = {line.get_gid(): line for line in lines}
        expected = {f"case{c}" for c in CASE_STYLES} | ({"fit"} if number in paper.FITS
                                                       else set())
        assert set(by_id) == expected and len(lines) == len(expected), number
        # solid, medium dashed, short dashed, dash-dotted; the fit dotted.
        assert [by_id[f"case{c}"].get_linestyle() for c in (1, 2, 3, 4)] == \
            ["-", "--", "--", "-."]
        if number in paper.FITS:
            assert by_id["fit"].get_linestyle() == ":"
        variable = {n: v for n, v, _ in paper.FIGURES}[number]
        for case, result in results.items():
            y = by_id[f"case{case}"].get_ydata()
            expected_y = np.degrees(result[variable]) if variable in ("phi", "theta", "psi") \
                else result[variable]
            np.testing.assert_array_equal(y, expected_y)


def test_every_case_shows_where_cases_coincide(results):
    from quadfmu.report.report import coinciding_cases

    groups = {}
    for number in FIGURES:
        ax = paper_figure(number, results).axes[0]
        lines = {line.get_gid(): line for line in ax.get_lines()}
        groups[number] = coinciding_cases(ax)
        markers = {c: lines[f"case{c}"].get_marker() for c in CASE_STYLES}
        assert len(set(markers.values())) == 4 and "None" not in markers.values(), number
        title = ax.get_legend().get_title().get_text()
        for group in groups[number]:
            # Markers of coinciding cases sit at different times, so none hides another.
            at = [set(np.asarray(lines[f"case{c}"].get_xdata())[
                lines[f"case{c}"].get_markevery()[0]::lines[f"case{c}"].get_markevery()[1]])
                for c in group]
            assert all(not (a & b) for i, a in enumerate(at) for b in at[i + 1:]), number
            assert "cases " + ", ".join(map(str, group[:-1])) + f" and {group[-1]} coincide" \
                in title, (number, title)
    # The issue's examples: all four U1 curves at m·g; three flat U2 lines at 0.
    assert groups[5] == [[1, 2, 3, 4]] and groups[7] == [[1, 3, 4]]


def test_medium_and_short_dashes_differ():
    # Both render as '--'; what tells them apart is the dash pattern, medium longer.
    medium, short = CASE_STYLES[2].spec[1], CASE_STYLES[3].spec[1]
    assert medium[0] > short[0]
    assert FIT_STYLE.name == "dotted"


def test_figures_json_describes_what_each_figure_draws(report_dir):
    described = json.loads((report_dir / "figures.json").read_text())["figures"]
    assert [d["figure"] for d in described] == FIGURES
    for d in described:
        styles = [c["style"] for c in d["curves"]]
        assert styles[:4] == ["solid", "medium dashed", "short dashed", "dash-dotted"]
        assert styles[4:] == (["dotted"] if d["figure"] in paper.FITS else [])
        assert all(c["points"] > 100 and c["t_end"] == 5.0 for c in d["curves"])
    phi = next(d for d in described if d["figure"] == 8)
    # Case 2 rolls to about 30 degrees at 5 s, as Fig. 8's fit says (1.2373 * 25).
    assert phi["curves"][1]["y_end"] == pytest.approx(30.9, rel=0.05)


def test_u1_figure_shows_the_hover_thrust_as_one_level(results):
    ax = paper_figure(5, results).axes[0]
    low, high = ax.get_ylim()
    weight = 1.0 * 9.81  # m*g of the paper set
    # The four U1 curves differ by 7e-7 N; the axis spans about +-1 % of m*g around them
    # (not the rounding), so 5 % bounds it from above with room.
    assert low < weight < high and (high - low) < 0.05 * weight


def test_report_html_has_the_table_and_every_figure(report_dir):
    class Collect(HTMLParser):
        def __init__(self):
            super().__init__()
            self.images, self.rows = [], []

        def handle_starttag(self, tag, attrs):
            attrs = dict(attrs)
            if tag == "img":
                self.images.append(attrs["src"])
            if tag == "tr" and "class" in attrs:
                self.rows.append(attrs["class"])

    page = Collect()
    page.feed((report_dir / "report.html").read_text())
    assert page.images == [figure_file(n) for n in FIGURES]
    assert page.rows.count("pass") == 18 and "fail" not in page.rows
    assert len(page.rows) == 25
