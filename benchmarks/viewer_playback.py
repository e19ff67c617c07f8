"""How smoothly the viewer plays back in a software-rendered browser.

    python benchmarks/viewer_playback.py [--viewport 640x400 ...] [--pixel-ratio 0.5]
                                         [--rows 1,2] [--seconds 4]

For each viewport (default 1280x800 and 640x400) and each row of CASES_MEASURED (runs of
5 s at 10 ms and at 1 ms, 30 s and 120 s: 501 to 12 001 samples; 1 to 8 vehicles
compared; plots on or off), it serves the playback on 127.0.0.1, opens it in Debian's
headless chromium (--disable-gpu: WebGL in SwiftShader, software compositing) at a fixed
pixel ratio, plays a second and then counts over `--seconds` of play:

- scene fps: the 3D frames the page renders (three.js's frame counter), what the eye sees;
- cursor/s: how often the plots' cursor shows a new time (the server sends 30 frames a
  second, viewer.playback.FRAME_RATE): near 30, the page keeps up with every frame;
- rAF/s: the page's animation frames;
- ms/frame: the browser's CPU time (all its processes, from /proc) per 3D frame: on a
  machine shared with other work the frame rate says how busy the machine was too, the
  CPU time far less so; gpu ms and page ms its two busy processes' shares (SwiftShader
  and the compositor; the page's scripts, layout and paint), and "fps 2 free" the frame
  rate two free cores would give, 1000 / the larger of the two (at most 60);
- load: the machine's 1-minute load average as the row starts.

The cases fly case 2 first (the vehicle rolls and drifts: every frame differs), then 3,
4 and 1. Measure changes side by side, in one run, on a quiet machine if there is one.
"""

from __future__ import annotations

import argparse
import os
import time

from quadfmu.model.paper import CASES
from quadfmu.viewer import app
from quadfmu.viewer.playback import Player
from quadfmu.viewer.scene import QuadScene
from quadfmu.viewer.trajectory import Trajectory, load_parameter_set, simulate_run

CHROMIUM = "/usr/bin/chromium"

COUNT = """(seconds) => new Promise(done => {
  // The time the plots' cursor shows: the page's line (viewer.plots.CURSOR_JS), or the
  // fallback's cursor series in the chart data.
  const cursor = () => {
    const u = Object.values(window.__viserTestpoints?.uplots || {})[0]?.chart;
    if (!u) return null;
    const line = u.over?.querySelector('.quadfmu-cursor');
    if (line) return line.dataset.t;
    const y = u.data[u.data.length - 1];
    for (let i = 0; i < y.length; i++) if (y[i] === 0) return u.data[0][i];
    return null; };
  const info = window.__viserTestpoints?.rendererInfo?.render;
  const scene0 = info ? info.frame : 0;
  let frames = 0, moves = 0, last = cursor(); const t0 = performance.now();
  const step = () => { frames++; const now = cursor(); if (now !== last) { moves++; last = now; }
    if (performance.now() - t0 < seconds * 1000) requestAnimationFrame(step);
    else done({frames, moves, scene: (info ? info.frame : 0) - scene0,
               seconds: (performance.now() - t0) / 1000}); };
  requestAnimationFrame(step);
})"""



# The cases flown, in this order: case 2 first (roll grows, Y drifts: the vehicle moves
# and turns every frame, as in Figs. 8 and 9), case 1 (hover: nothing moves) last.
CASE_ORDER = (2, 3, 4, 1)


def runs_of(seconds: float, vehicles: int, step: float = 0.01) -> list[Trajectory]:
    base = [simulate_run(CASES[c], stop_time=seconds, step=step, label=f"case {c}")
            for c in CASE_ORDER[:min(vehicles, 4)]]
    out = []
    for k in range(vehicles):
        run = base[k % len(base)]
        out.append(Trajectory(run.time, dict(run.values), dict(run.parameters),
                              label=f"{run.label} #{k + 1}"))
    return out


def measure(browser, runs, seconds: float, *, plots: bool = True,
            viewport=(1280, 800), pixel_ratio: float = 1.0) -> dict:
    params = load_parameter_set("paper")
    server = app.start_server("127.0.0.1", 0)
    scene = QuadScene(server, parameters=params, labels=app.run_labels(runs))
    player = Player(server, scene, runs, playing=False, plots=plots)
    player.start()
    context = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]})
    page = context.new_page()
    try:
        # A fixed pixel ratio: viser otherwise lowers it on its own after a few slow
        # seconds, in the middle of a measurement.
        page.goto(f"http://127.0.0.1:{server.get_port()}/?fixedDpr={pixel_ratio:g}")
        deadline = time.monotonic() + 60
        while plots and page.evaluate(
                "Object.keys(window.__viserTestpoints?.uplots || {}).length") < 4:
            if time.monotonic() > deadline:
                raise RuntimeError("the plots did not appear")
            page.wait_for_timeout(200)
        page.wait_for_timeout(3000)  # the first frames of a software renderer are slow
        player.play()
        page.wait_for_timeout(1000)  # into the run: its trail and arrows are drawn
        before = browser_cpu_seconds()
        result = page.evaluate(COUNT, seconds)
        after = browser_cpu_seconds()
        busy = {k: after[k] - before[k] for k in after}
    finally:
        context.close()
        player.stop()
        app.stop_server(server)
    scene_frames = max(result["scene"], 1)
    return {"scene_fps": result["scene"] / result["seconds"],
            "raf_fps": result["frames"] / result["seconds"],
            "cursor": result["moves"] / result["seconds"],
            "cpu_ms": 1000.0 * busy["all"] / scene_frames,
            "gpu_ms": 1000.0 * busy["gpu"] / scene_frames,
            "page_ms": 1000.0 * busy["page"] / scene_frames}


def browser_cpu_seconds() -> dict[str, float]:
    """CPU seconds (user + system) used so far by every process this one started (the
    Playwright driver, chromium and its renderer and GPU processes), from /proc, in all
    ("all") and by chromium's two busy processes: "gpu" (WebGL in SwiftShader and the
    compositor) and "page" (the renderer: scripts, layout, paint). CPU time, not wall
    time, so a machine busy with other work changes it far less than the frame rate; on
    two free cores the two run side by side, so the slower one sets the frame rate."""
    children: dict[int, list[int]] = {}
    times: dict[int, tuple[str, float]] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                command = f.read()
        except OSError:
            continue
        kind = ("gpu" if b"--type=gpu-process" in command
                else "page" if b"--type=renderer" in command else "other")
        pid, ppid = int(entry), int(fields[1])
        children.setdefault(ppid, []).append(pid)
        times[pid] = (kind, (int(fields[11]) + int(fields[12])) / tick)
    total = {"all": 0.0, "gpu": 0.0, "page": 0.0, "other": 0.0}
    todo = list(children.get(os.getpid(), []))
    while todo:
        pid = todo.pop()
        kind, seconds = times.get(pid, ("other", 0.0))
        total["all"] += seconds
        total[kind] += seconds
        todo.extend(children.get(pid, []))
    return total


# (run length s, step s, vehicles, plots): the rows of the table, for each viewport.
CASES_MEASURED = (
    (5.0, 0.01, 1, False),
    (5.0, 0.01, 1, True),
    (5.0, 0.001, 1, True),
    (5.0, 0.01, 2, True),
    (5.0, 0.01, 4, True),
    (5.0, 0.01, 8, True),
    (30.0, 0.01, 1, True),
    (120.0, 0.01, 1, True),
)


def main() -> None:
    from playwright.sync_api import sync_playwright

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--seconds", type=float, default=4.0, help="measured play, s")
    parser.add_argument("--viewport", action="append", metavar="WxH",
                        help="the page's size in pixels, repeatable "
                             "(default 1280x800 and 640x400)")
    parser.add_argument("--pixel-ratio", type=float, default=1.0,
                        help="the 3D view's pixel ratio (viser's fixedDpr; default 1)")
    parser.add_argument("--rows", default=None, metavar="I,J,...",
                        help="only these rows of CASES_MEASURED (0-based)")
    args = parser.parse_args()
    viewports = [tuple(int(x) for x in v.lower().split("x"))
                 for v in (args.viewport or ["1280x800", "640x400"])]
    rows = (CASES_MEASURED if args.rows is None
            else [CASES_MEASURED[int(i)] for i in args.rows.split(",")])
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores, "
          f"pixel ratio {args.pixel_ratio:g}, chromium {CHROMIUM}")
    print(f"{'viewport':>9} {'samples':>8} {'vehicles':>8} {'plots':>6} {'scene fps':>10} "
          f"{'cursor/s':>9} {'rAF/s':>6} {'ms/frame':>9} {'gpu ms':>7} {'page ms':>8} "
          f"{'fps 2 free':>10} {'load':>5}")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--no-sandbox", "--disable-gpu"])
        try:
            for viewport in viewports:
                for seconds, step, vehicles, plots in rows:
                    runs = runs_of(seconds, vehicles, step)
                    load = os.getloadavg()[0]
                    m = measure(browser, runs, args.seconds, plots=plots, viewport=viewport,
                                pixel_ratio=args.pixel_ratio)
                    cursor = f"{m['cursor']:9.1f}" if plots else f"{'-':>9}"
                    shown = "on" if plots else "off"
                    size = f"{viewport[0]}x{viewport[1]}"
                    free = min(1000.0 / max(m["gpu_ms"], m["page_ms"], 1e-9), 60.0)
                    print(f"{size:>9} {len(runs[0]):8d} {vehicles:8d} {shown:>6} "
                          f"{m['scene_fps']:10.1f} {cursor} {m['raf_fps']:6.1f} "
                          f"{m['cpu_ms']:9.1f} {m['gpu_ms']:7.1f} {m['page_ms']:8.1f} "
                          f"{free:10.1f} {load:5.2f}", flush=True)
        finally:
            browser.close()
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
