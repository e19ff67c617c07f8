"""The viewer in a real headless browser: Debian's chromium driven by Playwright.

The browser loads the viser page from a server on 127.0.0.1, and the tests read the
screenshots: the rotors' spin colours and the trail's magenta must appear in the 3D view,
and the picture must change while the run plays. Nothing is downloaded: chromium comes
from apt-get (/usr/bin/chromium), viser's client from its installed package, and the test
checks the page asks no other host.

Every wait here is on a condition (a colour in the picture, a value in the page, the flight's
state), polled until it holds: nothing sleeps for a time and then hopes. PATIENCE only
bounds a wait that would otherwise never end; it is not how long a test takes.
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

from quadfmu.model.paper import CASES  # noqa: E402
from quadfmu.viewer import app  # noqa: E402
from quadfmu.viewer import live as live_module  # noqa: E402
from quadfmu.viewer.frames import CCW, CW, SPIN_COLOURS  # noqa: E402
from quadfmu.viewer.live import CLOSED_LOOP, OPEN_LOOP, LiveFlight  # noqa: E402
from quadfmu.viewer.playback import Player  # noqa: E402
from quadfmu.viewer.scene import TRAIL_COLOUR, QuadScene  # noqa: E402
from quadfmu.viewer.series import run_colour  # noqa: E402
from quadfmu.viewer.trajectory import load_parameter_set, simulate_run  # noqa: E402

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
# The bound on every wait, s. On a quiet machine each condition holds within a second; at
# load 7-10 on the 2-core machine (a second full suite beside this one) a tab's first
# connection took over 10 s and a screenshot over 30 s, Playwright's default. Two minutes is
# far beyond what any healthy wait needs, so reaching it means a bug, not a slow machine.
PATIENCE = 120.0
# The live tests read the GUI and the flight, not the picture: their pages draw the 3D view
# at a quarter of the pixels (`quadfmu view --pixel-ratio`, the option for a machine with
# no GPU). At full size, the software renderer drawing the live flight's 30 frames a second
# took all the CPU a browser got at load 10-17 on two cores: a fill() or a screenshot then
# waited over two minutes.
LIVE_PIXEL_RATIO = 0.25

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
    # Playwright's own waits (screenshots, clicks, fills, expect) get the same bound.
    context.set_default_timeout(PATIENCE * 1000)
    sync_api.expect.set_options(timeout=PATIENCE * 1000)
    page = context.new_page()
    page.requested = []
    context.on("request", lambda request: page.requested.append(request.url))
    yield page
    context.close()


@pytest.fixture(scope="module")
def case2(fmu_path):
    return simulate_run(CASES[2], fmu=fmu_path, label="case 2")


def poll(read, done, *, interval=0.1):
    """read() again and again until done(value) holds (or PATIENCE runs out); the last
    value. The caller asserts on it, so a wait that ran out fails with what was seen."""
    deadline = time.monotonic() + PATIENCE
    while True:
        value = read()
        if done(value) or time.monotonic() > deadline:
            return value
        time.sleep(interval)


def wait_for_scene(page, predicate) -> bytes:
    """Screenshots until `predicate(colour_counts)` holds; the last shot otherwise."""
    return poll(page.screenshot, lambda png: predicate(colour_counts(png)))


def picture_change(before: bytes, after: bytes) -> float:
    """The mean |difference| of the scene's grey levels between two screenshots."""
    return float(np.mean(np.abs(scene_pixels(after) - scene_pixels(before))))


def vehicle_and_trail(counts) -> bool:
    return min(counts["ccw"], counts["cw"], counts["trail"]) >= MIN_PIXELS


def gui_row(page, label: str):
    """The row of the GUI control labelled `label`: the label and its input."""
    label = page.locator("label").filter(has_text=re.compile(f"^{re.escape(label)}$"))
    return page.locator(".mantine-Flex-root").filter(has=label).first


def number_box(page, label: str):
    """The number box of the GUI slider labelled `label`."""
    return gui_row(page, label).locator("input[type=text]").first


def wait_until(condition) -> bool:
    """True once condition() holds, polled every 50 ms; False if PATIENCE runs out."""
    return bool(poll(condition, bool, interval=0.05))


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
def live(page, fmu_path, monkeypatch):
    """(page, server, flight): the FMU flying live on 127.0.0.1, the page showing it; the
    page, the flight and the server closed afterwards."""
    # These tests check the GUI's wiring and the flight, not the frame rate: 5 frames and
    # 2 plot updates a second instead of 30 and 10, which a browser starved of CPU (load
    # 20 on two cores) still follows; at 30 it fell minutes behind (see LIVE_PIXEL_RATIO).
    monkeypatch.setattr(live_module, "DRAW_RATE", 5.0)
    monkeypatch.setattr(live_module, "PLOT_RATE", 2.0)
    server = app.start_server("127.0.0.1", 0)
    flight = None
    try:
        scene = QuadScene(server, parameters=PARAMS)
        flight = LiveFlight(server, scene, parameters=PARAMS, fmu_path=fmu_path)
        flight.start()
        page.goto(app.url_of(server, LIVE_PIXEL_RATIO))
        # Ready when the page holds the vehicle and the GUI: read from the page's state,
        # not from a screenshot (the other tests read the pixels).
        assert "/vehicle" in scene_nodes(page, lambda names: "/vehicle" in names)
        sync_api.expect(number_box(page, "n2")).to_be_visible()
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
    # Played on from 3 s to past 3.5 s (at 1×, half a second on a quiet machine).
    assert wait_until(lambda: player.now() > 3.5), player.now()
    player.pause()
    # The vehicle rolled further and the camera followed it over the grid: a visible
    # change, well above the noise of re-rendering one frame (a mean of 0 grey levels).
    after = poll(page.screenshot, lambda png: picture_change(before, png) > 1.0
                 and vehicle_and_trail(colour_counts(png)))
    (tmp_path / "t4.png").write_bytes(after)
    assert vehicle_and_trail(colour_counts(after))
    change = picture_change(before, after)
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
    flown = poll(flight.history, lambda h: h["U2"][-1] > 0 and h["p"][-1] > 0)
    assert flown["U2"][-1] > 0 and flown["p"][-1] > 0


def test_mode_control_renders_and_closes_the_loop_from_the_browser(live, tmp_path):
    page, server, flight = live
    mode = gui_row(page, "mode").locator("input").first
    assert mode.input_value() == OPEN_LOOP
    assert gui_row(page, "controller").locator("input").first.input_value() == "LQR"
    z_track, n2_track = (gui_row(page, n).locator("[role=slider]") for n in ("Z [m]", "n2"))
    assert z_track.get_attribute("aria-disabled") == "true"
    assert n2_track.get_attribute("aria-disabled") == "false"

    mode.click()
    page.get_by_role("option", name=CLOSED_LOOP).click()
    assert wait_until(lambda: flight.mode == CLOSED_LOOP)
    # The server's switch reaches the page: setpoint sliders on, rotor sliders off.
    sync_api.expect(z_track).to_have_attribute("aria-disabled", "false")
    sync_api.expect(n2_track).to_have_attribute("aria-disabled", "true")
    z_box = number_box(page, "Z [m]")
    z_box.fill("0.5")
    z_box.press("Enter")
    assert wait_until(lambda: flight.loop.target.Z == 0.5)
    # 2 cm: the closed-loop tests' NEAR (twice the PID's worst settling error); the flight
    # keeps wall-clock pace, so this is a few seconds, longer when the machine is busy.
    assert wait_until(lambda: abs(flight.history()["Z"][-1] - 0.5) < 0.02)
    # viser 1.1 leaves a disabled slider's number box editable: a speed typed there
    # reaches the server, which ignores it and puts the controller's command back.
    n2_box = number_box(page, "n2")
    n2_box.fill("3000")
    n2_box.press("Enter")
    sync_api.expect(n2_box).not_to_have_value("3000")
    assert 3000.0 not in flight.history()["n2"]
    # A second tab watches the same flight, in the same mode, at the same setpoint.
    other = page.context.new_page()
    other.goto(app.url_of(server, LIVE_PIXEL_RATIO))
    # The tab shows "Inactive" and no GUI until its websocket is up: under load that took
    # longer than the 10 s this test once allowed. Wait for the server to count it.
    assert wait_until(lambda: len(server.get_clients()) == 2), server.get_clients()
    other_mode = gui_row(other, "mode").locator("input").first
    sync_api.expect(other_mode).to_have_value(CLOSED_LOOP)
    sync_api.expect(number_box(other, "Z [m]")).to_have_value("0.5")


# viser's play button shows the "play" icon while the player is paused, "pause" while it plays.
PAUSED_ICON = "svg.tabler-icon-player-play-filled"


def press_play_button(page, *, playing: bool) -> None:
    """Space, as viser's player takes it, and then wait for the button to show the state."""
    page.keyboard.press("Space")
    sync_api.expect(page.locator(PAUSED_ICON)).to_have_count(0 if playing else 1)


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
    later = poll(page.screenshot, lambda png: picture_change(first, png) > 1.0)
    (tmp_path / "first.png").write_bytes(first)
    (tmp_path / "later.png").write_bytes(later)
    change = picture_change(first, later)
    assert change > 1.0, f"the exported run did not play (mean |Δ| = {change:.2f})"
    assert hosts(page.requested) == set(), f"the page asked other hosts: {hosts(page.requested)}"
    # Each of the four plots has a cursor, and it moved as the page played.
    start = (before["plots"] or [None])[0]

    def cursors() -> dict:
        return page.evaluate(EXPORT_CURSORS)

    after = poll(cursors, lambda c: len(c["plots"]) == 4 and all(c["plots"])
                 and (start is None or c["plots"][0]["t"] != start["t"]))
    assert len(after["plots"]) == 4 and all(after["plots"]), after
    assert start is None or after["plots"][0]["t"] != start["t"]
    # Paused (space, as viser's player takes it), every cursor shows the time played, at
    # that time on its plot's time axis.
    end = case2.time[-1]
    # The player shows its time to 0.1 s, the cursors the frame's (one frame of the export).
    shown = 0.05 + 1.0 / app.EXPORT_FRAME_RATE

    def settled(c) -> bool:  # the last frame before the pause has reached every cursor
        return all(p and p["t"] == c["time"] and abs(p["t"] - c["played"]) <= shown
                   for p in c["plots"])

    for _ in range(4):
        press_play_button(page, playing=False)
        paused = poll(cursors, settled)
        if 0.2 < paused["played"] < end - 0.2:
            break
        # Paused as the player turned round to the start (it resets the scene at its next
        # step only): play on a little and pause again.
        press_play_button(page, playing=True)
        poll(cursors, lambda c: 0.3 < c["played"] < end - 0.3)
    # Paused: nothing moves. (Half a second is a check that nothing happens, not a wait
    # for something: a slow machine can only make it easier to pass.)
    time.sleep(0.5)
    assert cursors() == paused
    for plot in paused["plots"]:
        assert plot["t"] == paused["time"]
        assert abs(plot["t"] - paused["played"]) <= shown  # the run starts at 0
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


def charts(page, count: int) -> dict[str, dict]:
    """The page's uPlot charts (title, series labels, cursor time) once `count` are drawn."""
    found = poll(lambda: page.evaluate(CHARTS), lambda found: len(found) >= count)
    return {c["title"]: c for c in found}


def scene_nodes(page, predicate) -> list[str]:
    """The names in the browser's scene tree, once `predicate(names)` holds (or time is up)."""
    return poll(lambda: page.evaluate(
        "() => Object.keys(window.__viserSceneTree?.getState() || {})"), predicate)


def cursor(page, title: str, done) -> float | None:
    """The cursor time of the chart `title`, once done(time) holds (or time is up)."""
    return poll(lambda: charts(page, 4).get(title, {}).get("cursor"),
                lambda now: now is not None and done(now))


def cursor_at(page, title: str, t: float) -> float | None:
    # The cursor sits at a sample's time, sent rounded to float64: 1e-9 s.
    return cursor(page, title, lambda now: abs(now - t) < 1e-9)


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
    # Played on from 1.25 s, the cursor follows: past 1.5 s (a quarter of a second at 1×).
    moved = cursor(page, "rotor speeds n1..n4", lambda now: now > 1.5)
    player.pause()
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
        png = poll(page.screenshot, lambda png: min(run_colour_pixels(png, first),
                                                    run_colour_pixels(png, second)) >= MIN_PIXELS)
        (tmp_path / "compare.png").write_bytes(png)
        counts = [run_colour_pixels(png, c) for c in (first, second)]
        assert min(counts) >= MIN_PIXELS, f"a run's colour is missing: {counts}"
        legend = page.locator("span", has_text="■■")
        sync_api.expect(legend).to_have_count(2)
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
    from quadfmu.viewer.sweep_view import colour_map, load_fan

    fan = load_fan(sweep_of_50)
    stop = threading.Event()
    thread = threading.Thread(target=app.serve_fan, args=(fan, PARAMS),
                              kwargs={"port": 0, "stop": stop}, daemon=True)
    import contextlib
    import io as io_
    with contextlib.redirect_stdout(io_.StringIO()) as printed:
        thread.start()
        assert wait_until(lambda: "http://" in printed.getvalue())
    url = re.search(r"(http://\S+/)", printed.getvalue()).group(1)
    try:
        page.goto(url)
        sync_api.expect(page.locator(".quadfmu-colour-bar")).to_have_count(1)
        def trails(names):
            return [n for n in names if n.startswith("/sweep/run_")]

        assert len(trails(scene_nodes(page, lambda names: len(trails(names)) >= 50))) == 50
        # Both ends of the colour map are in the picture: the fan is coloured by psi0.
        # A 1.5 px trail covers a few hundred pixels; 20 of one hue are a trail, not the
        # anti-aliased fringe of another.
        png = poll(page.screenshot, lambda png: all(
            run_colour_pixels(png, colour_map(end)) > 20 for end in (0.05, 0.95)))
        (tmp_path / "fan.png").write_bytes(png)
        for end in (0.05, 0.95):
            assert run_colour_pixels(png, colour_map(end)) > 20
    finally:
        page.context.close()
        stop.set()
        thread.join(timeout=10)


# Where three.js has the node `name` (its position and quaternion, w x y z, in the scene's E
# frame: the root node under which viser turns Z up) and the transparency and opacity of every
# material under it: what the page draws, not what the server sent.
NODE_IN_PAGE = """(name) => {
  const node = window.__viserMutable?.nodeRefFromName?.[name];
  if (!node) return null;
  const p = node.position, q = node.quaternion, materials = [];
  node.traverse(o => { if (o.material) materials.push([o.material.transparent,
                                                       o.material.opacity]); });
  return {position: [p.x, p.y, p.z], wxyz: [q.w, q.x, q.y, q.z], materials};
}"""


def test_a_gnc_run_shows_the_ghost_at_the_estimate_and_the_imu_against_the_truth(
        case2, page, tmp_path):
    """The browser draws a translucent vehicle at the estimated pose (the truth moved and
    turned: tests/viewer/test_viewer_estimate.py), the true one opaque at the truth, and
    the raw IMU's two plots of measured against true signals."""
    from test_viewer_estimate import OFFSET, with_estimate

    from quadfmu.viewer.frames import GHOST_OPACITY

    gnc = with_estimate(case2)
    server = app.start_server("127.0.0.1", 0)
    scene = QuadScene(server, parameters=PARAMS, estimates=[True])
    player = Player(server, scene, gnc, playing=False)
    try:
        player.seek(3.0)
        page.goto(app.url_of(server, LIVE_PIXEL_RATIO))  # the page's state, not its pixels
        i = gnc.index_at(3.0)
        estimate = np.array([gnc[f"estimator.{n}"][i] for n in "XYZ"])

        def ghost_placed(node):
            return node is not None and node["materials"] and np.allclose(
                node["position"], estimate, atol=1e-5)

        ghost = poll(lambda: page.evaluate(NODE_IN_PAGE, "/estimate"), ghost_placed)
        vehicle = page.evaluate(NODE_IN_PAGE, "/vehicle")
        # float32 poses on the wire: 1e-5 m for positions of a few metres.
        np.testing.assert_allclose(ghost["position"], estimate, atol=1e-5)
        np.testing.assert_allclose(np.subtract(ghost["position"], vehicle["position"]), OFFSET,
                                   atol=1e-5)
        assert all(transparent and opacity == pytest.approx(GHOST_OPACITY)
                   for transparent, opacity in ghost["materials"]), ghost["materials"]
        assert not any(transparent for transparent, _ in
                       page.evaluate(NODE_IN_PAGE, "/vehicle/body")["materials"])
        found = charts(page, 6)
        assert found["accelerometer imu_a against ax_B ay_B az_B"]["labels"] == [
            f"{n} [m/s²]" for n in ("imu_ax", "imu_ay", "imu_az", "ax_B", "ay_B", "az_B")]
        assert found["gyroscope imu_g against p q r"]["labels"] == [
            f"{n} [°/s]" for n in ("imu_gx", "imu_gy", "imu_gz", "p", "q", "r")]
        (tmp_path / "gnc.png").write_bytes(page.screenshot())
    finally:
        page.context.close()
        player.stop()
        app.stop_server(server)
