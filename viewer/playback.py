"""Playback of finished runs: play, pause, scrub, speed, loop; the plots' cursor follows.

Compared runs share one timeline, from the earliest start to the latest end; a run that
has ended (or not begun) holds its last (first) sample.

The playback clock is anchored, not accumulated: while playing, the run's time is
t_anchor + speed·(wall − wall_anchor), and every play, pause, scrub or change of speed
sets a new anchor. The frame shown is the last sample at or before that time.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import viser

from .plots import Plots
from .readouts import Readouts
from .scene import QuadScene, add_view_controls
from .trajectory import Trajectory

FRAME_RATE = 30.0  # frames per second sent to the browsers
READOUT_RATE = 10.0  # readout updates per second while playing
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


class Player:
    """Plays Trajectories on a QuadScene (one vehicle each), with its controls and plots in
    the GUI panel."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: QuadScene,
        trajectory: Trajectory | list[Trajectory],
        *,
        speed: float = 1.0,
        loop: bool = True,
        playing: bool = True,
        plots: bool = True,
    ) -> None:
        self.server = server
        self.scene = scene
        runs = list(trajectory) if isinstance(trajectory, list | tuple) else [trajectory]
        if len(runs) != scene.runs:
            raise ValueError(f"{len(runs)} runs for a scene of {scene.runs} vehicles")
        self.runs = runs
        self.trajectory = runs[0]
        self._positions = [r.positions() for r in runs]
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._index: tuple[int, ...] = ()
        self._readout_wall = -float("inf")
        t0 = min(float(r.time[0]) for r in runs)
        self.t_end = max(float(r.time[-1]) for r in runs)
        self.t0 = t0
        self._anchor_time = t0
        self._anchor_wall = time.monotonic()
        self._playing = playing
        self._speed = float(speed)

        gui = server.gui
        with gui.add_folder("Playback"):
            for run in runs:
                label = run.label or "run"
                gui.add_markdown(f"**{label}** · {len(run)} samples · {run.duration:g} s")
            self.play_button = gui.add_button("Pause" if playing else "Play")
            self.time_slider = gui.add_slider(
                "time [s]",
                min=t0,
                max=self.t_end,
                step=min(_slider_step(r) for r in runs),
                initial_value=t0,
            )
            options = SPEEDS if str(_short(speed)) in SPEEDS else (*SPEEDS, str(_short(speed)))
            self.speed_dropdown = gui.add_dropdown("speed ×", options, initial_value=_short(speed))
            self.loop_checkbox = gui.add_checkbox("loop", initial_value=loop)
            if scene.runs > 1:
                self.legend = gui.add_markdown(scene.legend_markdown())
        self.plots = Plots(server, runs) if plots else None
        self.readouts = Readouts(server, scene.labels)
        add_view_controls(server, scene, np.vstack(self._positions))

        self.play_button.on_click(lambda _: self.toggle())
        self.time_slider.on_update(self._on_scrub)
        self.speed_dropdown.on_update(lambda e: self.set_speed(float(e.target.value)))

        for k, positions in enumerate(self._positions):
            scene.set_path(positions, k)
        scene.look_at_vehicle(self._positions[0][0])
        self.seek(t0)

    # -- controls ---------------------------------------------------------------------------
    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def loop(self) -> bool:
        return bool(self.loop_checkbox.value)

    def now(self) -> float:
        """The run's time shown at this instant."""
        with self._lock:
            if not self._playing:
                return self._anchor_time
            return self._anchor_time + self._speed * (time.monotonic() - self._anchor_wall)

    def _reanchor(self, t: float) -> None:
        self._anchor_time = t
        self._anchor_wall = time.monotonic()

    def play(self) -> None:
        with self._lock:
            if self._playing:
                return
            t = self._anchor_time
            if t >= self.t_end:
                t = self.t0  # play again from the start
            self._reanchor(t)
            self._playing = True
            self.play_button.label = "Pause"

    def pause(self) -> None:
        with self._lock:
            if not self._playing:
                return
            self._reanchor(self.now())
            self._playing = False
            self.play_button.label = "Play"

    def toggle(self) -> None:
        if self._playing:
            self.pause()
        else:
            self.play()

    def set_speed(self, speed: float) -> None:
        if not speed > 0:
            raise ValueError(f"playback speed must be positive, got {speed}")
        with self._lock:
            self._reanchor(self.now())
            self._speed = float(speed)

    def seek(self, t: float) -> None:
        """Shows the run at time t (clamped) and keeps playing from there if playing."""
        t = min(max(float(t), self.t0), self.t_end)
        with self._lock:
            self._reanchor(t)
        self._draw(t, force=True)

    def _on_scrub(self, event) -> None:
        if event.client is None:
            return  # our own update of the slider while playing
        self.seek(float(event.target.value))

    # -- drawing -----------------------------------------------------------------------------
    def _draw(self, t: float, *, force: bool = False) -> None:
        index = tuple(r.index_at(t) for r in self.runs)
        if index == self._index and not force:
            return
        self._index = index
        samples = [r.sample(i) for r, i in zip(self.runs, index, strict=True)]
        self.scene.show_all(samples, list(index))  # trails by index: see QuadScene.set_path
        # The readouts' table, re-laid out by the page at every change, at READOUT_RATE
        # while playing (no one reads numbers changing faster); at once otherwise.
        wall = time.monotonic()
        if force or not self._playing or wall - self._readout_wall >= 1.0 / READOUT_RATE:
            self._readout_wall = wall
            if len(samples) == 1:
                self.readouts.show(samples[0])
            else:
                self.readouts.show(samples=samples)
        # One run shows its sample's time; compared runs, each at its own last sample, the
        # timeline's.
        shown = samples[0]["time"] if len(samples) == 1 else min(max(t, self.t0), self.t_end)
        if self.plots is not None:
            self.plots.set_time(shown)
        self.time_slider.value = round(shown, 6)

    def tick(self) -> None:
        """Advances to the current time; wraps or stops at the end of the run."""
        t = self.now()
        if t > self.t_end:
            with self._lock:
                if self.loop:
                    t = self.t0
                    self._reanchor(t)
                else:
                    t = self.t_end
                    self._reanchor(t)
                    self._playing = False
                    self.play_button.label = "Play"
        self._draw(t)
        self.scene.settle_cameras()

    def start(self) -> None:
        """Runs the playback clock in a background thread until `stop()`."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="quadfmu-playback", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / FRAME_RATE
        while not self._stop.wait(period):
            self.tick()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None


def _short(x: float) -> str:
    return f"{x:g}"


def _slider_step(trajectory: Trajectory) -> float:
    if len(trajectory) < 2:
        return 0.01
    return float(min(trajectory.time[1] - trajectory.time[0], 0.01))
