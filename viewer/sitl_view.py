"""`quadfmu sitl --view`: the flight ArduPilot flies, shown live in the browser.

The bridge calls `push(t, state, inputs)` every frame (1200 a simulated second): it only
keeps the latest sample and, every SAMPLE_PERIOD of simulated time, a point of the trail. A
thread of its own draws the latest at DRAW_RATE, so the browser never holds the bridge (and
ArduPilot's lock-step) back.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping

import numpy as np

from .app import announce, start_server, stop_server
from .readouts import Readouts
from .scene import QuadScene
from .trails import GrowingTrail

DRAW_RATE = 30.0  # frames per second sent to the browsers
SAMPLE_PERIOD = 0.02  # s of simulated time between trail points


class LiveView:
    """A viser server showing the vehicle at the latest pushed sample."""

    def __init__(self, parameters: Mapping[str, float], *, host: str = "127.0.0.1",
                 port: int = 8080) -> None:
        self.server = start_server(host, port)
        self.scene = QuadScene(self.server, parameters=parameters)
        self.readouts = Readouts(self.server)
        self.status = self.server.gui.add_markdown("waiting for ArduPilot")
        self._trail = GrowingTrail(self.scene.trail_tolerance)
        self._points: list[tuple[float, float, float]] = []
        self._lock = threading.Lock()
        self._sample: dict[str, float] | None = None
        self._next_point = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="quadfmu-sitl-view",
                                        daemon=True)
        self._thread.start()
        announce(self.server, "ArduPilot's flight")

    def push(self, t: float, names: tuple[str, ...], values: list[float]) -> None:
        """The vehicle at time t (s): the outputs `names` have `values` (kept as given: the
        bridge makes a new list every frame)."""
        if t < self._next_point - SAMPLE_PERIOD:  # time went back: the vehicle was reset
            with self._lock:
                self._points.clear()
            self._next_point = 0.0
        with self._lock:
            self._sample = (t, names, values)
            if t >= self._next_point:
                at = [names.index(n) for n in ("X", "Y", "Z")]
                self._points.append(tuple(values[i] for i in at))
                self._next_point = t + SAMPLE_PERIOD

    def draw(self) -> None:
        with self._lock:
            latest = self._sample
            points = np.array(self._points, dtype=float).reshape(-1, 3)
        if latest is None:
            return
        t, names, values = latest
        sample = {"time": t, **dict(zip(names, values, strict=True))}
        trail = self._trail.update(points, len(points))
        self.scene.show(sample, trail)
        self.scene.settle_cameras()
        self.readouts.show(sample)
        self.status.content = f"t = {sample['time']:.2f} s, flown by ArduPilot"

    def _run(self) -> None:
        while not self._stop.wait(1.0 / DRAW_RATE):
            self.draw()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        stop_server(self.server)
