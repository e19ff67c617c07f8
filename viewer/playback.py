"""Playback of a finished run: play, pause, scrub, speed, loop.

The playback clock is anchored, not accumulated: while playing, the run's time is
t_anchor + speed·(wall − wall_anchor), and every play, pause, scrub or change of speed
sets a new anchor. The frame shown is the last sample at or before that time.
"""

from __future__ import annotations

import threading
import time

import viser

from .scene import QuadScene, Readouts, add_view_controls
from .trajectory import Trajectory

FRAME_RATE = 30.0  # frames per second sent to the browsers
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")


class Player:
    """Plays a Trajectory on a QuadScene, with its controls in the GUI panel."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: QuadScene,
        trajectory: Trajectory,
        *,
        speed: float = 1.0,
        loop: bool = True,
        playing: bool = True,
    ) -> None:
        self.server = server
        self.scene = scene
        self.trajectory = trajectory
        self._positions = trajectory.positions()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._index = -1
        t0 = float(trajectory.time[0])
        self._anchor_time = t0
        self._anchor_wall = time.monotonic()
        self._playing = playing
        self._speed = float(speed)

        gui = server.gui
        with gui.add_folder("Playback"):
            label = trajectory.label or "run"
            gui.add_markdown(f"**{label}** · {len(trajectory)} samples · {trajectory.duration:g} s")
            self.play_button = gui.add_button("Pause" if playing else "Play")
            self.time_slider = gui.add_slider(
                "time [s]",
                min=t0,
                max=float(trajectory.time[-1]),
                step=_slider_step(trajectory),
                initial_value=t0,
            )
            options = SPEEDS if str(_short(speed)) in SPEEDS else (*SPEEDS, str(_short(speed)))
            self.speed_dropdown = gui.add_dropdown("speed ×", options, initial_value=_short(speed))
            self.loop_checkbox = gui.add_checkbox("loop", initial_value=loop)
        self.readouts = Readouts(server)
        add_view_controls(server, scene, self._positions)

        self.play_button.on_click(lambda _: self.toggle())
        self.time_slider.on_update(self._on_scrub)
        self.speed_dropdown.on_update(lambda e: self.set_speed(float(e.target.value)))

        scene.set_path(self._positions)
        scene.look_at_vehicle(self._positions[0])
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
            if t >= self.trajectory.time[-1]:
                t = float(self.trajectory.time[0])  # play again from the start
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
        time_ = self.trajectory.time
        t = min(max(float(t), float(time_[0])), float(time_[-1]))
        with self._lock:
            self._reanchor(t)
        self._draw(t, force=True)

    def _on_scrub(self, event) -> None:
        if event.client is None:
            return  # our own update of the slider while playing
        self.seek(float(event.target.value))

    # -- drawing -----------------------------------------------------------------------------
    def _draw(self, t: float, *, force: bool = False) -> None:
        i = self.trajectory.index_at(t)
        if i == self._index and not force:
            return
        self._index = i
        sample = self.trajectory.sample(i)
        self.scene.show(sample, self._positions[: i + 1])
        self.readouts.show(sample)
        self.time_slider.value = round(sample["time"], 6)

    def tick(self) -> None:
        """Advances to the current time; wraps or stops at the end of the run."""
        time_ = self.trajectory.time
        t = self.now()
        if t > time_[-1]:
            with self._lock:
                if self.loop:
                    t = float(time_[0])
                    self._reanchor(t)
                else:
                    t = float(time_[-1])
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
