"""The viewer in a real headless browser: Debian's chromium driven by Playwright.

The browser loads the viser page from a server on 127.0.0.1, and the tests read the
screenshots: the rotors' spin colours and the trail's magenta must appear in the 3D view,
and the picture must change while the run plays. Nothing is downloaded: chromium comes
from apt-get (/usr/bin/chromium), viser's client from its installed package, and the test
checks the page asks no other host.
"""

from __future__ import annotations

import colorsys
import io
import re
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

pytest.importorskip("viser", reason="viser is in the 'viewer' extra")
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is in the 'dev' extra")
PIL = pytest.importorskip("PIL.Image", reason="Pillow comes with rerun-sdk and matplotlib")

from quadfmu.paper import CASES  # noqa: E402
from viewer import app  # noqa: E402
from viewer.frames import CCW, CW, SPIN_COLOURS  # noqa: E402
from viewer.live import CLOSED_LOOP, OPEN_LOOP, LiveFlight  # noqa: E402
from viewer.playback import Player  # noqa: E402
from viewer.scene import TRAIL_COLOUR, QuadScene  # noqa: E402
from viewer.series import run_colour  # noqa: E402
from viewer.trajectory import load_parameter_set, simulate_run  # noqa: E402

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = {"width": 1280, "height": 800}
# The 3D view without viser's GUI panel (right), its WebGL notice (top left) and its
# orientation gizmo (bottom left), in screenshot pixels: (left, top, right, bottom).
SCENE_BOX = (0, 160, 930, 740)
# Enough pixels of one colour to be an object, not anti-aliasing: a rotor disc at the
# default camera distance covers thousands of pixels, the trail hundreds.
MIN_PIXELS = 150
PARAMS = load_parameter_set("paper")

pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason=f"chromium not found at {CHROMIUM} (CI installs it: apt-get install chromium)",
)


def _hue(rgb) -> float:
    return colorsys.rgb_to_hsv(*(c / 255 for c in rgb))[0] * 360


def colour_counts(png: bytes) -> dict[str, int]:
    """Pixels of the scene box whose hue is that of each object, saturated enough to be no
    shade of the grey grid. Lighting changes a surface's brightness, not its hue, so each
    class is a band of ±12° around the colour the scene draws with."""
    image = PIL.open(io.BytesIO(png)).convert("RGB").crop(SCENE_BOX)
    hsv = np.asarray(image.convert("HSV"), dtype=float)
    hue, sat, val = hsv[..., 0] * 360 / 255, hsv[..., 1] / 255, hsv[..., 2] / 255
    vivid = (sat > 0.35) & (val > 0.25)
    out = {}
    classes = (("ccw", SPIN_COLOURS[CCW]), ("cw", SPIN_COLOURS[CW]), ("trail", TRAIL_COLOUR))
    for name, rgb in classes:
        distance = np.abs((hue - _hue(rgb) + 180) % 360 - 180)
        out[name] = int(np.count_nonzero(vivid & (distance < 12)))
    return out


def scene_pixels(png: bytes) -> np.ndarray:
    image = PIL.open(io.BytesIO(png)).convert("L").crop(SCENE_BOX)
    return np.asarray(image, dtype=float)


@pytest.fixture(scope="module")
def browser():
    # Playwright starts chromium with a fresh temporary profile (--user-data-dir) of its own.
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                     args=CHROMIUM_FLAGS)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def page(browser):
    """A page in a context of its own: closing the context closes its connections, so the
    server under test stops at once instead of waiting out keep-alive sockets."""
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    page.requested = []
    context.on("request", lambda request: page.requested.append(request.url))
    yield page
    context.close()


@pytest.fixture(scope="module")
def case2(fmu_path):
    return simulate_run(CASES[2], fmu=fmu_path, label="case 2")


def wait_for_scene(page, predicate, timeout=25.0) -> bytes:
    """Screenshots until `predicate(colour_counts)` holds; the last shot otherwise."""
    deadline = time.monotonic() + timeout
    while True:
        png = page.screenshot()
        if predicate(colour_counts(png)) or time.monotonic() > deadline:
            return png
        page.wait_for_timeout(250)


def vehicle_and_trail(counts) -> bool:
    return min(counts["ccw"], counts["cw"], counts["trail"]) >= MIN_PIXELS


def gui_row(page, label: str):
    """The row of the GUI control labelled `label`: the label and its input."""
    label = page.locator("label").filter(has_text=re.compile(f"^{re.escape(label)}$"))
    return page.locator(".mantine-Flex-root").filter(has=label).first


def number_box(page, label: str):
    """The number box of the GUI slider labelled `label`."""
    return gui_row(page, label).locator("input[type=text]").first


def wait_until(condition, timeout=10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)
    return condition()


def hosts(urls) -> set[str]:
    web = ("http", "https", "ws", "wss")
    return {urlparse(u).netloc for u in urls if urlparse(u).scheme in web}


@pytest.fixture
def served_case2(case2):
    server = app.start_server("127.0.0.1", 0)
    scene = QuadScene(server, parameters=PARAMS)
    player = Player(server, scene, case2, playing=False)
    player.seek(3.0)
    player.start()
    yield server, player
    player.stop()
    app.stop_server(server)


@pytest.fixture
def live(page, fmu_path):
    """(page, server, flight): the FMU flying live on 127.0.0.1, the page showing it; the
    page, the flight and the server closed afterwards."""
    server = app.start_server("127.0.0.1", 0)
    flight = None
    try:
        scene = QuadScene(server, parameters=PARAMS)
        flight = LiveFlight(server, scene, parameters=PARAMS, fmu_path=fmu_path)
        flight.start()
        page.goto(f"http://127.0.0.1:{server.get_port()}/")
        wait_for_scene(page, lambda c: min(c["ccw"], c["cw"]) >= MIN_PIXELS)
        yield page, server, flight
    finally:
        page.context.close()  # drops the browser's connections: the server stops at once
        if flight is not None:
            flight.close()
        app.stop_server(server)


def test_browser_renders_vehicle_and_trail_and_the_picture_changes_as_it_plays(
    served_case2, page, tmp_path
):
    # (served_case2 first: the page closes before the server stops, so it stops at once.)
    server, player = served_case2
    url = f"http://127.0.0.1:{server.get_port()}/"
    page.goto(url)
    before = wait_for_scene(page, vehicle_and_trail)
    (tmp_path / "t3.png").write_bytes(before)
    counts = colour_counts(before)
    cameras = [c.camera.look_at for c in server.get_clients().values()]
    assert vehicle_and_trail(counts), f"vehicle or trail not in the picture: {counts}, {cameras}"

    player.play()
    page.wait_for_timeout(1200)
    player.pause()
    page.wait_for_timeout(400)  # let the last frame reach the browser and render
    after = page.screenshot()
    (tmp_path / "t4.png").write_bytes(after)
    # 1.2 s of play from 3 s at 1×; 3.5 s allows for a slow start on a loaded machine.
    assert player.now() > 3.5
    assert vehicle_and_trail(colour_counts(after))
    # The vehicle rolled further and the camera followed it over the grid: a visible
    # change, well above the noise of re-rendering one frame (a mean of 0 grey levels).
    change = np.mean(np.abs(scene_pixels(after) - scene_pixels(before)))
    assert change > 1.0, f"the picture did not change while playing (mean |Δ| = {change:.2f})"

    # A second tab watches the same run.
    other = page.context.new_page()
    other.goto(url)
    assert vehicle_and_trail(colour_counts(wait_for_scene(other, vehicle_and_trail)))
    # Both tabs are connected: the first and this one.
    assert wait_until(lambda: len(server.get_clients()) == 2)
    assert hosts(page.requested) == {f"127.0.0.1:{server.get_port()}"}


def test_live_flight_follows_a_rotor_speed_typed_into_the_browser(live, tmp_path):
    page, server, flight = live
    n2 = number_box(page, "n2")
    # The slider's step is 0.5 rpm: the box shows the hover speed to that step.
    assert float(n2.input_value()) == pytest.approx(flight.hover, abs=0.5)
    n2.fill("3700")
    n2.press("Enter")
    assert wait_until(lambda: flight.rpm[1] == 3700.0)
    # Less thrust on rotor 2 (right) than on 4 (left): U2 > 0 rolls the vehicle (eq. 18).
    # Checked on the roll rate, which grows while U2 > 0 acts: phi itself wraps to -pi once
    # the vehicle has rolled past 180 deg, which a busy machine's catch-up steps can reach.
    time.sleep(0.5)
    flown = flight.history()
    assert flown["U2"][-1] > 0 and flown["p"][-1] > 0
    (tmp_path / "live.png").write_bytes(page.screenshot())


def test_mode_control_renders_and_closes_the_loop_from_the_browser(live, tmp_path):
    page, server, flight = live
    mode = gui_row(page, "mode").locator("input").first
    assert mode.input_value() == OPEN_LOOP
    assert gui_row(page, "controller").locator("input").first.input_value() == "LQR"
    z_track, n2_track = (gui_row(page, n).locator("[role=slider]") for n in ("Z [m]", "n2"))
    assert z_track.get_attribute("aria-disabled") == "true"
    assert n2_track.get_attribute("aria-disabled") == "false"
    (tmp_path / "open-loop.png").write_bytes(page.screenshot())

    mode.click()
    page.get_by_role("option", name=CLOSED_LOOP).click()
    assert wait_until(lambda: flight.mode == CLOSED_LOOP)
    # The server's switch reaches the page: setpoint sliders on, rotor sliders off.
    sync_api.expect(z_track).to_have_attribute("aria-disabled", "false", timeout=10_000)
    sync_api.expect(n2_track).to_have_attribute("aria-disabled", "true", timeout=10_000)
    z_box = number_box(page, "Z [m]")
    z_box.fill("0.5")
    z_box.press("Enter")
    assert wait_until(lambda: flight.loop.target.Z == 0.5)
    # 2 cm: the closed-loop tests' NEAR (twice the PID's worst settling error); 15 s of
    # wall clock covers the 0.5 s ramp and settling on a loaded machine.
    assert wait_until(lambda: abs(flight.history()["Z"][-1] - 0.5) < 0.02, timeout=15.0)
    # viser 1.1 leaves a disabled slider's number box editable: a speed typed there
    # reaches the server, which ignores it and puts the controller's command back.
    n2_box = number_box(page, "n2")
    n2_box.fill("3000")
    n2_box.press("Enter")
    sync_api.expect(n2_box).not_to_have_value("3000", timeout=10_000)
    assert 3000.0 not in flight.history()["n2"]
    (tmp_path / "closed-loop.png").write_bytes(page.screenshot())
    # A second tab watches the same flight, in the same mode, at the same setpoint.
    other = page.context.new_page()
    other.goto(f"http://127.0.0.1:{server.get_port()}/")
    other_mode = gui_row(other, "mode").locator("input").first
    sync_api.expect(other_mode).to_have_value(CLOSED_LOOP, timeout=10_000)
    sync_api.expect(number_box(other, "Z [m]")).to_have_value("0.5", timeout=10_000)


EXPORT_CURSORS = """() => ({time: window.__quadfmuTime,
    played: parseFloat(document.querySelector('input')?.value),
    plots: [...document.querySelectorAll('.quadfmu-plot')].map(p => {
        const l = p.querySelector('.quadfmu-cursor'), d = p.dataset;
        if (!l || l.style.display === 'none') return null;
        const box = p.getBoundingClientRect(), at = l.getBoundingClientRect().left - box.left;
        return {t: parseFloat(l.dataset.t), x: at / box.width,
                x0: +d.x0, x1: +d.x1, t0: +d.t0, t1: +d.t1}; })})"""


def test_exported_page_plays_the_run_without_python(page, case2, tmp_path):
    path = app.export_run(case2, PARAMS, tmp_path / "case2.html")
    page.goto(path.as_uri())
    first = wait_for_scene(page, lambda c: min(c["ccw"], c["cw"]) >= MIN_PIXELS)
    assert min(colour_counts(first)["ccw"], colour_counts(first)["cw"]) >= MIN_PIXELS
    before = page.evaluate(EXPORT_CURSORS)
    page.wait_for_timeout(1500)
    later = page.screenshot()
    (tmp_path / "first.png").write_bytes(first)
    (tmp_path / "later.png").write_bytes(later)
    change = np.mean(np.abs(scene_pixels(later) - scene_pixels(first)))
    assert change > 1.0, f"the exported run did not play (mean |Δ| = {change:.2f})"
    assert hosts(page.requested) == set(), f"the page asked other hosts: {hosts(page.requested)}"
    # Each of the four plots has a cursor, and it moved as the page played.
    after = page.evaluate(EXPORT_CURSORS)
    assert len(after["plots"]) == 4 and all(after["plots"]), after
    assert after["plots"][0]["t"] != before["plots"][0]["t"]
    # Paused (space, as viser's player takes it), every cursor shows the time played, at
    # that time on its plot's time axis.
    for _ in range(4):
        page.keyboard.press("Space")
        page.wait_for_timeout(1000)
        paused = page.evaluate(EXPORT_CURSORS)
        if 0.2 < paused["played"] < case2.time[-1] - 0.2:
            break
        # Paused as the player turned round to the start (it resets the scene at its next
        # step only): play on a little and pause again.
        page.keyboard.press("Space")
        page.wait_for_timeout(700)
    page.wait_for_timeout(500)
    assert page.evaluate(EXPORT_CURSORS) == paused  # paused: nothing moves
    for plot in paused["plots"]:
        assert plot["t"] == paused["time"]
        # The player shows its time to 0.1 s; the run starts at 0.
        assert abs(plot["t"] - paused["played"]) <= 0.05 + 1.0 / app.EXPORT_FRAME_RATE
        on_axis = plot["x0"] + (plot["t"] - plot["t0"]) / (plot["t1"] - plot["t0"]) * (
            plot["x1"] - plot["x0"])
        assert plot["x0"] < plot["x"] < plot["x1"]
        assert abs(plot["x"] - on_axis) < 1.5 / 324  # a pixel and a half of the 324 px plot


# ---- plots, comparisons, sweeps ---------------------------------------------------------------

CHARTS = """() => Object.values(window.__viserTestpoints?.uplots || {}).map(u => ({
    title: u.chart.root.querySelector('.u-title')?.textContent,
    labels: u.chart.series.slice(1).map(s => s.label),
    // The page's cursor line: the time it shows, and where it is drawn, read back as a
    // time through the chart's own scale, with the time one pixel spans.
    cursor: (() => { const l = u.chart.over?.querySelector('.quadfmu-cursor');
                     return l && l.style.display !== 'none' ? parseFloat(l.dataset.t) : null; })(),
    drawn_at: (() => { const l = u.chart.over?.querySelector('.quadfmu-cursor');
                       if (!l) return null;
                       const x = l.getBoundingClientRect().left
                                 - u.chart.over.getBoundingClientRect().left;
                       return u.chart.posToVal(x, 'x'); })(),
    pixel: (u.chart.scales.x.max - u.chart.scales.x.min) / u.chart.over.clientWidth,
}))"""


def charts(page, count: int, timeout=20.0) -> list[dict]:
    """The page's uPlot charts (title, series labels, cursor time) once `count` are drawn."""
    deadline = time.monotonic() + timeout
    while True:
        found = page.evaluate(CHARTS)
        if len(found) >= count or time.monotonic() > deadline:
            return {c["title"]: c for c in found}
        page.wait_for_timeout(200)


def scene_nodes(page, predicate, timeout=20.0) -> list[str]:
    """The names in the browser's scene tree, once `predicate(names)` holds (or time is up)."""
    deadline = time.monotonic() + timeout
    while True:
        names = page.evaluate(
            "() => Object.keys(window.__viserSceneTree?.getState() || {})")
        if predicate(names) or time.monotonic() > deadline:
            return names
        page.wait_for_timeout(200)


def cursor_at(page, title: str, t: float, timeout=10.0) -> float | None:
    deadline = time.monotonic() + timeout
    while True:
        now = charts(page, 1)[title]["cursor"]
        # The cursor sits at a sample's time, sent rounded to float64: 1e-9 s.
        if (now is not None and abs(now - t) < 1e-9) or time.monotonic() > deadline:
            return now
        page.wait_for_timeout(100)


def test_plots_show_each_group_with_the_papers_fit_and_a_cursor_that_follows_playback(
    served_case2, page, tmp_path
):
    server, player = served_case2
    page.goto(f"http://127.0.0.1:{server.get_port()}/")
    found = charts(page, 4)
    assert set(found) == {"attitude φ θ ψ", "position X Y Z", "rotor speeds n1..n4",
                          "controls U1..U4"}
    # One series per output and the paper's fits of case 2 (Figs. 8 and 9); the cursor is
    # a line the page draws, not a series.
    assert found["attitude φ θ ψ"]["labels"] == ["φ [°]", "Fig. 8 fit", "θ [°]", "ψ [°]"]
    assert found["position X Y Z"]["labels"] == ["X [m]", "Y [m]", "Fig. 9 fit", "Z [m]"]
    assert len(found["rotor speeds n1..n4"]["labels"]) == 4
    assert found["controls U1..U4"]["labels"][1] == "U2 [N·m]"
    assert cursor_at(page, "attitude φ θ ψ", 3.0) == pytest.approx(3.0, abs=1e-9)
    player.seek(1.25)  # a scrub
    assert cursor_at(page, "position X Y Z", 1.25) == pytest.approx(1.25, abs=1e-9)
    # Every chart's line is drawn where its own scale puts 1.25 s, to a pixel.
    for chart in charts(page, 4).values():
        assert chart["cursor"] == pytest.approx(1.25, abs=1e-9)
        assert abs(chart["drawn_at"] - 1.25) <= chart["pixel"], chart
    player.play()
    page.wait_for_timeout(800)
    moved = charts(page, 4)["rotor speeds n1..n4"]["cursor"]
    player.pause()
    # Played on from 1.25 s: 0.8 s of play at 1× moves it past 1.5 s even when slow.
    assert moved is not None and moved > 1.5
    (tmp_path / "plots.png").write_bytes(page.screenshot())


def run_colour_pixels(png: bytes, rgb) -> int:
    image = PIL.open(io.BytesIO(png)).convert("RGB").crop(SCENE_BOX)
    hsv = np.asarray(image.convert("HSV"), dtype=float)
    hue, sat, val = hsv[..., 0] * 360 / 255, hsv[..., 1] / 255, hsv[..., 2] / 255
    distance = np.abs((hue - _hue(rgb) + 180) % 360 - 180)
    # The same ±12° hue band as colour_counts.
    return int(np.count_nonzero((sat > 0.35) & (val > 0.2) & (distance < 12)))


def test_two_runs_show_two_vehicles_in_their_colours_with_a_legend(case2, fmu_path, page,
                                                                  tmp_path):
    case3 = simulate_run(CASES[3], fmu=fmu_path, label="case 3")
    server = app.start_server("127.0.0.1", 0)
    runs = [case2, case3]
    scene = QuadScene(server, parameters=PARAMS, labels=app.run_labels(runs))
    player = Player(server, scene, runs, playing=False)
    try:
        player.seek(4.0)
        scene.frame_camera(np.vstack([r.positions() for r in runs]))
        page.goto(f"http://127.0.0.1:{server.get_port()}/")
        wanted = {"/vehicle", "/vehicle_2", "/trail", "/trail_2"}
        assert wanted <= set(scene_nodes(page, lambda names: wanted <= set(names)))
        first, second = run_colour(0), run_colour(1)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            png = page.screenshot()
            if min(run_colour_pixels(png, first), run_colour_pixels(png, second)) >= MIN_PIXELS:
                break
            page.wait_for_timeout(250)
        (tmp_path / "compare.png").write_bytes(png)
        counts = [run_colour_pixels(png, c) for c in (first, second)]
        assert min(counts) >= MIN_PIXELS, f"a run's colour is missing: {counts}"
        legend = page.locator("span", has_text="■■")
        sync_api.expect(legend).to_have_count(2, timeout=10_000)
        styles = [legend.nth(k).get_attribute("style") for k in range(2)]
        # The browser writes the colours back as rgb(...).
        assert styles == [f"color: rgb({', '.join(map(str, c))});" for c in (first, second)]
        found = charts(page, 4)
        # Each run's φ θ ψ and each run's fit (Fig. 8 of case 2, Fig. 11 of case 3).
        assert found["attitude φ θ ψ"]["labels"] == [
            "case 2 φ [°]", "Fig. 8 fit", "case 2 θ [°]", "case 2 ψ [°]",
            "case 3 φ [°]", "case 3 θ [°]", "Fig. 11 fit", "case 3 ψ [°]"]
    finally:
        page.context.close()
        player.stop()
        app.stop_server(server)


def test_a_sweep_of_50_trajectories_draws_50_trails_and_a_colour_bar(sweep_of_50, page,
                                                                     tmp_path):
    from viewer.sweep_view import colour_map, load_fan

    fan = load_fan(sweep_of_50)
    stop = threading.Event()
    thread = threading.Thread(target=app.serve_fan, args=(fan, PARAMS),
                              kwargs={"port": 0, "stop": stop}, daemon=True)
    import contextlib
    import io as io_
    with contextlib.redirect_stdout(io_.StringIO()) as printed:
        thread.start()
        assert wait_until(lambda: "http://" in printed.getvalue(), timeout=20)
    url = re.search(r"(http://\S+/)", printed.getvalue()).group(1)
    try:
        page.goto(url)
        sync_api.expect(page.locator(".quadfmu-colour-bar")).to_have_count(1, timeout=15_000)
        def trails(names):
            return [n for n in names if n.startswith("/sweep/run_")]

        assert len(trails(scene_nodes(page, lambda names: len(trails(names)) >= 50))) == 50
        page.wait_for_timeout(1500)
        png = page.screenshot()
        (tmp_path / "fan.png").write_bytes(png)
        # Both ends of the colour map are in the picture: the fan is coloured by psi0.
        # A 1.5 px trail covers a few hundred pixels; 20 of one hue are a trail, not the
        # anti-aliased fringe of another.
        for end in (0.05, 0.95):
            assert run_colour_pixels(png, colour_map(end)) > 20
    finally:
        page.context.close()
        stop.set()
        thread.join(timeout=10)
