"""Serving a run or a live flight, and exporting a run as a file a browser plays alone.

`serve` starts a viser server (127.0.0.1 unless told otherwise), prints its URL, never
opens a browser, and runs until SIGINT or SIGTERM (Ctrl-C), then stops its threads, the
FMU and the server and returns normally.
"""

from __future__ import annotations

import contextlib
import io
import signal
import sys
import threading
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser

from quadfmu.files import atomic_write

from .scene import QuadScene, add_view_controls
from .series import unique_names
from .trajectory import Trajectory

EXPORT_FRAME_RATE = 30.0  # frames per second of the exported recording
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


def start_server(host: str = "127.0.0.1", port: int = 8080) -> viser.ViserServer:
    """A viser server on host:port (the next free port if that one is taken; 0 for any).

    viser's own banner is swallowed: `serve` prints the one URL a user needs. The panel is
    docked at the right edge beside the 3D view, not floating over it: the view a software
    renderer draws every frame is then only as wide as it is seen, and the plots cover
    none of it."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, verbose=False, label="quadfmu")
    panel = getattr(server.gui, "main_panel", None)
    if panel is not None:
        panel.dock_right()
    else:  # viser before main_panel: the same docked panel
        server.gui.configure_theme(control_layout="collapsible")
    return server


def url_of(server: viser.ViserServer, pixel_ratio: float | None = None) -> str:
    """The page's address; with `pixel_ratio`, the 3D view drawn at that many pixels per
    screen pixel (viser's fixedDpr: below 1 a software renderer draws fewer pixels)."""
    host = server.get_host()
    shown = f"[{host}]" if ":" in host else host
    query = "" if pixel_ratio is None else f"?fixedDpr={pixel_ratio:g}"
    return f"http://{shown}:{server.get_port()}/{query}"


def check_pixel_ratio(pixel_ratio: float | None) -> float | None:
    if pixel_ratio is not None and not 0.1 <= pixel_ratio <= 4.0:
        raise ValueError(f"--pixel-ratio must lie in [0.1, 4], got {pixel_ratio:g}")
    return pixel_ratio


def stop_server(server: viser.ViserServer) -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def wait_for_stop(stop: threading.Event, ready=None) -> None:
    """Blocks until `stop` is set, by SIGINT or SIGTERM when called in the main thread;
    `ready()` (the announcement of the URL) runs once the signals are caught, so that a
    Ctrl-C the moment the URL shows stops the server as any other."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        if ready is not None:
            ready()
        while not stop.wait(0.2):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def announce(server: viser.ViserServer, what: str, pixel_ratio: float | None = None) -> None:
    host = server.get_host()
    print(f"quadfmu view: {what} at {url_of(server, pixel_ratio)} (Ctrl-C to stop)",
          flush=True)
    if host not in LOOPBACK_HOSTS:
        print(
            f"quadfmu view: warning: listening on {host}, reachable from other machines",
            file=sys.stderr,
            flush=True,
        )


def serve_run(
    trajectory: Trajectory | list[Trajectory],
    parameters: Mapping[str, float],
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    speed: float = 1.0,
    loop: bool = True,
    playing: bool = True,
    stop: threading.Event | None = None,
    rerun_url: str | None = None,
    pixel_ratio: float | None = None,
) -> int:
    """Plays finished runs in the browser until stopped (several: compared in one scene);
    `pixel_ratio` goes into the URL printed (url_of)."""
    from .playback import Player

    runs = _as_runs(trajectory)
    if rerun_url:
        from .rerun_export import send_runs

        send_runs(runs, rerun_url, parameters=parameters)
    server = start_server(host, port)
    player = None
    try:
        scene = QuadScene(server, parameters=parameters, labels=run_labels(runs),
                          estimates=[r.has_estimate() for r in runs])
        player = Player(server, scene, runs, speed=speed, loop=loop, playing=playing)
        player.start()
        what = f"playing {', '.join(r.label or 'the run' for r in runs)}"
        wait_for_stop(stop or threading.Event(), lambda: announce(server, what, pixel_ratio))
    finally:
        if player is not None:
            player.stop()
        stop_server(server)
    print("quadfmu view: stopped", flush=True)
    return 0


def _as_runs(trajectory) -> list[Trajectory]:
    return list(trajectory) if isinstance(trajectory, list | tuple) else [trajectory]


def run_labels(runs: list[Trajectory]) -> list[str]:
    """A label per run, unique (a second "case 2" becomes "case 2 (2)")."""
    return unique_names([run.label or f"run {k + 1}" for k, run in enumerate(runs)],
                        lambda base, n: f"{base} ({n})")


def serve_live(
    parameters: Mapping[str, float],
    *,
    rpm: tuple[float, float, float, float] | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    step: float = 0.01,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    rerun_url: str | None = None,
    pixel_ratio: float | None = None,
) -> int:
    """Flies the FMU live in the browser until stopped."""
    from .live import LiveFlight

    stream = None
    if rerun_url:
        from .rerun_export import LiveRerun

        stream = LiveRerun(rerun_url, parameters)
    server = start_server(host, port)
    flight = None
    try:
        scene = QuadScene(server, parameters=parameters)
        flight = LiveFlight(
            server,
            scene,
            parameters=parameters,
            rpm=rpm,
            step=step,
            speed=speed,
            rerun_stream=stream,
        )
        flight.start()
        wait_for_stop(stop or threading.Event(),
                      lambda: announce(server, "live flight", pixel_ratio))
    finally:
        if flight is not None:
            flight.close()
        stop_server(server)
        if stream is not None:
            stream.close()
    print("quadfmu view: stopped", flush=True)
    return 0


def _record_camera(serializer, look_at, offset) -> bool:
    """Records a camera move that follows the vehicle; False where this viser lacks the
    hook. The serializer records what the server broadcasts, and a server broadcasts no
    per-client camera, so the move is inserted as the message a client camera gets (a
    private part of viser 1.x, hence the fallback to the whole-run view)."""
    try:
        from viser import _messages

        look_at = tuple(float(x) for x in look_at)
        position = tuple(float(x) for x in np.asarray(look_at) + offset)
        serializer._insert_message(_messages.SetCameraPositionMessage(position))
        serializer._insert_message(_messages.SetCameraLookAtMessage(look_at))
    except (ImportError, AttributeError, TypeError):
        return False
    return True


def _record_time(serializer, t: float) -> None:
    """Records the frame's time for the exported page's plot cursor (viewer.export_page):
    a RunJavascriptMessage, which viser's file player runs as it plays (where this viser
    lacks it, the page's plots have no cursor)."""
    try:
        from viser import _messages

        serializer._insert_message(
            _messages.RunJavascriptMessage(source=f"window.__quadfmuTime = {float(t)!r};"))
    except (ImportError, AttributeError, TypeError):
        pass


def export_run(
    trajectory: Trajectory,
    parameters: Mapping[str, float],
    path: str | Path,
    *,
    frame_rate: float = EXPORT_FRAME_RATE,
) -> Path:
    """One run as a file; see export_runs."""
    return export_runs([trajectory], parameters, path, frame_rate=frame_rate)


def export_runs(
    runs: list[Trajectory],
    parameters: Mapping[str, float],
    path: str | Path,
    *,
    frame_rate: float = EXPORT_FRAME_RATE,
) -> Path:
    """Writes runs (several: compared in one scene) as a file a user can send:

    - `.html` a standalone page that plays them (viser's client and the scene recording in
      one file) with an overlay of what viser does not record (its GUI panel is not
      serialized): the legend of the runs and static plots of every group (viewer.series)
      with the paper's fits and a cursor at the time played;
    - `.rrd` a rerun recording (viewer.rerun_export, its blueprint included);
    - anything else viser's `.viser` scene recording.

    The camera follows the first vehicle."""
    path = Path(path)
    if path.suffix.lower() == ".rrd":
        from .rerun_export import write_runs_rrd

        return write_runs_rrd(runs, path, parameters=parameters)
    server = start_server("127.0.0.1", 0)
    try:
        scene = QuadScene(server, parameters=parameters, hud=True, labels=run_labels(runs),
                          estimates=[r.has_estimate() for r in runs])
        # viser's file player redraws labels on child nodes late, so the rotor numbers
        # would trail behind their rotors. The body axes still tell them apart: X_B (red)
        # runs through rotor 1, Y_B (green) through rotor 4.
        for nodes in scene.vehicles:
            for label in nodes.rotor_labels.values():
                label.visible = False
            if nodes.name_label is not None:
                nodes.name_label.visible = False
        positions = [r.positions() for r in runs]
        for k, p in enumerate(positions):
            scene.set_path(p, k)
        scene.frame_camera(np.vstack(positions))  # what a viewer sees if it cannot follow
        serializer = server.get_scene_serializer()
        follow = True
        t0 = min(float(r.time[0]) for r in runs)
        t_end = max(float(r.time[-1]) for r in runs)
        n_frames = int(np.floor((t_end - t0) * frame_rate + 1e-9)) + 1
        for k in range(n_frames):
            t = t0 + k / frame_rate
            index = [r.index_at(t) for r in runs]
            samples = [r.sample(i) for r, i in zip(runs, index, strict=True)]
            scene.show_all(samples, index)
            # The plots' cursor: the time shown, as the live viewer's (viewer.playback).
            _record_time(serializer, samples[0]["time"] if len(runs) == 1 else min(t, t_end))
            if follow:
                follow = _record_camera(serializer, positions[0][index[0]],
                                        scene.camera_offset)
            serializer.insert_sleep(1.0 / frame_rate)
        if path.suffix.lower() in (".html", ".htm"):
            from .export_page import runs_overlay, with_overlay

            data = with_overlay(serializer.as_html(), runs_overlay(runs, scene)).encode()
        else:
            data = serializer.serialize()
    finally:
        stop_server(server)
    return _write_atomically(path, data)


def _write_atomically(path: Path, data: bytes) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def _fan_scene(server: viser.ViserServer, fan, parameters: Mapping[str, float]) -> QuadScene:
    """The fan's trails, the vehicle at the first run's start, the camera on the fan."""
    from .sweep_view import draw_fan

    scene = QuadScene(server, parameters=parameters)
    draw_fan(server, fan)
    scene.fan = True
    first = fan.positions[0][0]
    scene.show({"X": first[0], "Y": first[1], "Z": first[2],
                "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0})
    scene.frame_camera(np.vstack(fan.positions))
    return scene


def serve_fan(
    fan,
    parameters: Mapping[str, float],
    *,
    host: str = "127.0.0.1",
    port: int = 8080,
    stop: threading.Event | None = None,
    rerun_url: str | None = None,
    pixel_ratio: float | None = None,
) -> int:
    """Shows a sweep's fan of trails with its colour bar until stopped."""
    if rerun_url:
        from .rerun_export import send_fan

        send_fan(fan, rerun_url, parameters=parameters)
    server = start_server(host, port)
    try:
        scene = _fan_scene(server, fan, parameters)
        with server.gui.add_folder("Sweep"):
            server.gui.add_markdown(f"**{fan.label}**")
            server.gui.add_markdown(fan.colour_bar_html())
        add_view_controls(server, scene, np.vstack(fan.positions))
        wait_for_stop(stop or threading.Event(),
                      lambda: announce(server, "showing " + fan.label, pixel_ratio))
    finally:
        stop_server(server)
    print("quadfmu view: stopped", flush=True)
    return 0


def export_fan(fan, parameters: Mapping[str, float], path: str | Path) -> Path:
    """A sweep's fan as `.html` (a page, the colour bar in an overlay), `.rrd` (rerun) or
    `.viser`."""
    path = Path(path)
    if path.suffix.lower() == ".rrd":
        from .rerun_export import write_fan_rrd

        return write_fan_rrd(fan, path, parameters=parameters)
    server = start_server("127.0.0.1", 0)
    try:
        _fan_scene(server, fan, parameters)
        serializer = server.get_scene_serializer()
        serializer.insert_sleep(0.1)
        if path.suffix.lower() in (".html", ".htm"):
            from .export_page import fan_overlay, with_overlay

            data = with_overlay(serializer.as_html(), fan_overlay(fan)).encode()
        else:
            data = serializer.serialize()
    finally:
        stop_server(server)
    return _write_atomically(path, data)
