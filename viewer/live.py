"""Live flight: the FMU stepping in real time inside the server, flown from the GUI.

A quadfmu.fmu.stepper.Stepper runs the co-simulation FMU; a background thread steps it every
communication step h at wall-clock pace (times `speed`), at t_k = k·h, never accumulated.
The GUI's "mode" chooses who sets the rotor speeds:

- open loop: the user, with the n1..n4 sliders or the U1..U4 mixer (quadfmu.model.vehicle's,
  solved for ω²), so a pure roll, pitch or yaw torque shows the paper's basic movements;
- closed loop: an LQR or cascaded PID (quadfmu.control.closed_loop) flies to the setpoint
  sliders' X, Y, Z and ψ; the rotor and mixer sliders show its commands.

Switching is bumpless. `step_once` advances one step whatever the wall clock says, so tests
fly faster than real time. All browsers share one flight, kept on the server.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser

import quadfmu
from quadfmu.control import Setpoint
from quadfmu.control.closed_loop import (
    CONTROLLERS,
    SETPOINT_SPEED,
    YAW_RATE,
    ClosedLoop,
    vehicle_parameters,
)
from quadfmu.fmu.stepper import Stepper
from quadfmu.model.paper import CASES
from quadfmu.model.vehicle import (
    RPM_PER_RAD_S,
    layout_of,
    mixer_matrix,
    omega_squared_from_controls,
    vehicle,
)

from .history import History
from .plots import Plots
from .readouts import Readouts
from .scene import QuadScene, add_view_controls
from .series import SETPOINTS
from .trails import GrowingTrail
from .trajectory import CONTROLS, RPM, Trajectory

DRAW_RATE = 30.0  # frames per second sent to the browsers
HISTORY_SECONDS = 120.0  # simulated seconds of history kept for the trail
# The rotor speed sliders reach MAX_RPM, or twice the hover speed for a small vehicle that
# hovers faster (the crazyflie2 set hovers at 17 785 rpm), rpm.
MAX_RPM = 8000.0
# If the stepping thread falls this far behind the wall clock (a slow machine, a paused
# debugger), it drops the backlog instead of racing to catch up, s.
MAX_LAG = 0.5
# The plots show the last this many simulated seconds, and are redrawn this often, Hz.
PLOT_WINDOW = 10.0
PLOT_RATE = 10.0

OPEN_LOOP, CLOSED_LOOP = "open loop", "closed loop"
MODES = (OPEN_LOOP, CLOSED_LOOP)
# Ranges of the position setpoint sliders, m. Closing the loop farther out widens a range
# to take the vehicle in (the setpoint starts where the vehicle is).
SETPOINT_RANGES = {"X": (-5.0, 5.0), "Y": (-5.0, 5.0), "Z": (-2.0, 6.0)}


class LiveFlight:
    """Real-time flight of the FMU: open loop from sliders for n1..n4 and a U1..U4 mixer,
    or closed loop by a controller flying to setpoint sliders for X, Y, Z and yaw."""

    def __init__(
        self,
        server: viser.ViserServer,
        scene: QuadScene,
        *,
        parameters: Mapping[str, float],
        rpm: tuple[float, float, float, float] | None = None,
        step: float = 0.01,
        speed: float = 1.0,
        fmu_path: str | Path | None = None,
        rerun_stream=None,
    ) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.server = server
        self.scene = scene
        self.parameters = dict(parameters)
        self.speed = float(speed)
        self.rerun_stream = rerun_stream
        self.hover = quadfmu.hover_rpm(self.parameters)
        self.vehicle = vehicle(vehicle_parameters(self.parameters))
        self.max_rpm = max(MAX_RPM, 1000.0 * math.ceil(2.0 * self.hover / 1000.0))
        self._initial_rpm = tuple(float(n) for n in (rpm or (self.hover,) * 4))
        self._rpm = list(self._initial_rpm)
        self.stepper = Stepper(step=step, rpm=self._initial_rpm, parameters=self.parameters,
                               fmu=fmu_path)
        self._u_from_fmu_after: int | None = None  # the U sliders show the FMU's U after k
        # The U1..U4 sliders go through quadfmu.control's inverse of the FMU's mixer, '+'
        # (the paper's) or 'X' as the vehicle is built.
        self.layout = layout_of(int(self.stepper.parameters["configuration"]))
        self.loop = ClosedLoop(self.parameters, step=self.stepper.step)
        self._mode = OPEN_LOOP
        self._lock = threading.RLock()
        self._quiet = threading.local()
        self._paused = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._anchor: tuple[float, int] | None = None  # (wall time, step) the pace counts from
        self._history = History(int(HISTORY_SECONDS / step) + 1)
        self._trail = GrowingTrail(scene.trail_tolerance)
        self._outputs = self.stepper.outputs()  # at t_k, what a controller sees
        self._record(self._outputs)
        self._build_gui()
        self.scene.look_at_vehicle(np.zeros(3))
        self.draw()

    # -- GUI ------------------------------------------------------------------------------
    @contextlib.contextmanager
    def _quietly(self):
        """Writes to the GUI from the server, not a user's change. viser runs the update
        callbacks of a value the server assigns at once, in the assigning thread, and a
        browser's changes on its thread pool, so a flag of this thread tells them apart."""
        before = getattr(self._quiet, "on", False)
        self._quiet.on = True
        try:
            yield
        finally:
            self._quiet.on = before

    def _from_user(self) -> bool:
        return not getattr(self._quiet, "on", False)

    def _build_gui(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Live flight"):
            self.status = gui.add_markdown("")
            self.mode_dropdown = gui.add_dropdown(
                "mode",
                MODES,
                initial_value=self._mode,
                hint="open loop: you set the rotor speeds; closed loop: a controller flies "
                "to the setpoint",
            )
            self.pause_button = gui.add_button("Pause")
            self.reset_button = gui.add_button("Reset")
            self.case_buttons = gui.add_button_group("Table 1 case", ("1", "2", "3", "4"))
            self.hover_button = gui.add_button(f"Hover ({self.hover:.1f} rpm)")
        with gui.add_folder("Closed loop: setpoint"):
            self.controller_dropdown = gui.add_dropdown(
                "controller", CONTROLLERS, initial_value=self.loop.name
            )
            here = self._outputs
            self.setpoint_sliders = {
                name: gui.add_slider(
                    f"{name} [m]",
                    min=lo,
                    max=hi,
                    step=0.01,
                    initial_value=float(np.clip(here[name], lo, hi)),
                    disabled=True,
                )
                for name, (lo, hi) in SETPOINT_RANGES.items()
            }
            self.setpoint_sliders["psi"] = gui.add_slider(
                "ψ [°]",
                min=-180.0,
                max=180.0,
                step=1.0,
                initial_value=math.degrees(here["psi"]),
                disabled=True,
            )
            self.loop_note = gui.add_markdown("")
        with gui.add_folder("Rotor speeds n1..n4 [rpm]"):
            self.rpm_sliders = [
                gui.add_slider(
                    f"n{i + 1}", min=0.0, max=self.max_rpm, step=0.5, initial_value=self._rpm[i]
                )
                for i in range(4)
            ]
        U = [self._outputs[n] for n in CONTROLS]  # the FMU's, for the initial speeds
        omega_max_sq = np.full(4, (self.max_rpm / RPM_PER_RAD_S) ** 2)
        u1_max = float(math.ceil(mixer_matrix(self.vehicle)[0] @ omega_max_sq))
        with gui.add_folder("Mixer U1..U4 (eqs. 16, 18-20)"):
            self.u_sliders = [
                gui.add_slider("U1 [N]", min=0.0, max=u1_max, step=1e-3, initial_value=U[0]),
                gui.add_slider("U2 [N·m]", min=-0.05, max=0.05, step=1e-5, initial_value=U[1]),
                gui.add_slider("U3 [N·m]", min=-0.05, max=0.05, step=1e-5, initial_value=U[2]),
                gui.add_slider("U4 [N·m]", min=-0.01, max=0.01, step=1e-6, initial_value=U[3]),
            ]
            self.mixer_note = gui.add_markdown("")
        self.plots = Plots(self.server, [self._window()], cursor=False, setpoints=True)
        self._plotted = -math.inf
        self.readouts = Readouts(self.server)
        add_view_controls(self.server, self.scene)

        self.mode_dropdown.on_update(lambda e: self._from_user() and self.set_mode(e.target.value))
        self.controller_dropdown.on_update(
            lambda e: self._from_user() and self.set_controller(e.target.value)
        )
        self.pause_button.on_click(lambda _: self.toggle_pause())
        self.reset_button.on_click(lambda _: self.reset())
        self.hover_button.on_click(lambda _: self._on_rpm_button((self.hover,) * 4))
        self.case_buttons.on_click(lambda e: self._on_rpm_button(CASES[int(e.target.value)]))
        for slider in self.rpm_sliders:
            slider.on_update(lambda _: self._on_rpm_slider())
        for slider in self.u_sliders:
            slider.on_update(lambda _: self._on_mixer_slider())
        for slider in self.setpoint_sliders.values():
            slider.on_update(lambda _: self._on_setpoint_slider())
        self._show_mode()

    def _show_mode(self) -> None:
        """Enables the sliders of the mode flown and disables the others; the open loop's
        presets are hidden in closed loop (viser cannot disable a button group)."""
        closed = self._mode == CLOSED_LOOP
        for slider in self.rpm_sliders:
            slider.disabled = closed
        for slider in self.u_sliders:
            slider.disabled = closed
        for button in (self.case_buttons, self.hover_button):
            button.visible = not closed
        for slider in self.setpoint_sliders.values():
            slider.disabled = not closed
        with self._quietly():
            self.mode_dropdown.value = self._mode
            self.controller_dropdown.value = self.loop.name
        if closed:
            self.mixer_note.content = "Closed loop: the controller's commands."
        else:
            self.mixer_note.content = ""
            self.loop_note.content = (
                f"Choose **{CLOSED_LOOP}** above and the controller flies to these sliders "
                f"(the setpoint follows them at {SETPOINT_SPEED:g} m/s and "
                f"{math.degrees(YAW_RATE):g}°/s)."
            )

    def _on_rpm_button(self, rpm) -> None:
        if self._mode == OPEN_LOOP:  # the buttons are hidden in closed loop
            self.set_rpm(rpm)

    def _on_rpm_slider(self) -> None:
        if not self._from_user() or self._mode != OPEN_LOOP:
            return
        self.set_rpm(tuple(float(s.value) for s in self.rpm_sliders))

    def _on_mixer_slider(self) -> None:
        if not self._from_user() or self._mode != OPEN_LOOP:
            return
        omega_sq = omega_squared_from_controls([float(s.value) for s in self.u_sliders],
                                               self.vehicle, layout=self.layout)
        if np.all(omega_sq >= 0):
            self.mixer_note.content = ""
        else:
            rotors = [str(i + 1) for i, w2 in enumerate(omega_sq) if w2 < 0]
            self.mixer_note.content = (
                f"**Not reachable:** rotor {', '.join(rotors)} would need ω² < 0; set to 0 rpm."
            )
        rpm = np.sqrt(np.clip(omega_sq, 0.0, None)) * RPM_PER_RAD_S
        self.set_rpm(tuple(min(float(n), self.max_rpm) for n in rpm), from_mixer=True)

    def _on_setpoint_slider(self) -> None:
        if not self._from_user() or self._mode != CLOSED_LOOP:
            return
        value = {name: float(s.value) for name, s in self.setpoint_sliders.items()}
        target = Setpoint(X=value["X"], Y=value["Y"], Z=value["Z"], psi=math.radians(value["psi"]))
        with self._lock:
            self.loop.target = target

    def set_rpm(self, rpm, *, from_mixer: bool = False) -> None:
        """The rotor speeds used from the next step on, in open loop; the sliders follow."""
        rpm = [float(n) for n in rpm]
        top = self.max_rpm
        if len(rpm) != 4 or not all(0.0 <= n <= top and math.isfinite(n) for n in rpm):
            raise ValueError(f"four rotor speeds in [0, {top:g}] rpm expected, got {rpm}")
        with self._lock:
            if self._mode != OPEN_LOOP:
                raise RuntimeError(
                    f"in {self._mode} the controller sets the rotor speeds; "
                    f"set the mode to {OPEN_LOOP} first"
                )
            self._rpm = rpm
            self._show_rpm(rpm, mixer=not from_mixer)
            if not from_mixer:
                self.mixer_note.content = ""

    def _show_rpm(self, rpm, *, mixer: bool = True) -> None:
        """Puts rotor speeds on the n1..n4 sliders and, with `mixer`, has the mixer's show
        the FMU's U1..U4 once it has flown a step with them (clipped to the sliders'
        ranges; the readouts give the exact values)."""
        with self._quietly():
            for slider, n in zip(self.rpm_sliders, rpm, strict=True):
                slider.value = float(min(n, slider.max))
        if mixer:
            self._u_from_fmu_after = self.stepper.k

    def _show_fmu_controls(self, sample: Mapping[str, float]) -> None:
        with self._quietly():
            for slider, name in zip(self.u_sliders, CONTROLS, strict=True):
                slider.value = float(np.clip(sample[name], slider.min, slider.max))

    @property
    def rpm(self) -> tuple[float, float, float, float]:
        return tuple(self._rpm)

    # -- open and closed loop -------------------------------------------------------------
    @property
    def mode(self) -> str:
        """OPEN_LOOP or CLOSED_LOOP."""
        return self._mode

    def set_mode(self, mode: str) -> None:
        """Open loop (the sliders set the rotor speeds) or closed loop (the controller
        flies to the setpoint), switched without a bump: into closed loop the setpoint
        starts at the vehicle's position and yaw and the controller is reset; into open
        loop the rotors keep the controller's last command."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
        with self._lock:
            if mode != self._mode:
                self._mode = mode
                if mode == CLOSED_LOOP:
                    self._engage()
                else:
                    self._show_rpm(self._rpm)
            self._show_mode()
        self.draw()

    def set_controller(self, name: str) -> None:
        """The controller that flies in closed loop (one of closed_loop.CONTROLLERS);
        chosen in flight it takes over, reset, at the same setpoint."""
        with self._lock:
            self.loop.select(name)
            self._show_mode()
        self.draw()

    def _engage(self) -> None:
        """The controller takes over at the vehicle; the setpoint sliders move there."""
        target = self.loop.engage(self._outputs)
        with self._quietly():
            for name in SETPOINT_RANGES:
                slider, value = self.setpoint_sliders[name], getattr(target, name)
                lo, hi = SETPOINT_RANGES[name]
                slider.min = min(lo, math.floor(value) - 1.0)
                slider.max = max(hi, math.ceil(value) + 1.0)
                slider.value = value
            self.setpoint_sliders["psi"].value = math.degrees(target.psi)

    def _loop_markdown(self) -> str:
        loop = self.loop
        flying = loop.flying
        if loop.catching:
            return (
                f"**PID catching** the vehicle: braking it to a hover, then **{loop.name}** "
                "takes over from where it stops and flies to the setpoint sliders."
            )
        s, sample = loop.setpoint, self._history.last()
        off = math.dist((s.X, s.Y, s.Z), (sample["X"], sample["Y"], sample["Z"]))
        return (
            f"**{loop.name}** flying to X · Y · Z = {s.X:.2f} · {s.Y:.2f} · {s.Z:.2f} m, "
            f"ψ = {math.degrees(s.psi):.1f}° (on its way to the sliders at "
            f"{SETPOINT_SPEED:g} m/s, {math.degrees(YAW_RATE):g}°/s); off by {off:.3f} m. "
            f"Rotor limit {flying.max_rpm:.0f} rpm, reached in {flying.saturated_steps} steps."
        )

    # -- stepping -------------------------------------------------------------------------
    def _record(self, outputs: Mapping[str, float]) -> dict[str, float]:
        sample = dict(outputs)
        sample["time"] = self.stepper.time
        for name, n in zip(RPM, self._rpm, strict=True):
            sample[name] = n
        closed = self._mode == CLOSED_LOOP
        setpoint = self.loop.setpoint
        for name, recorded in SETPOINTS.items():
            sample[recorded] = getattr(setpoint, name) if closed else math.nan
        self._history.append(sample)
        return sample

    def step_once(self) -> dict[str, float]:
        """Advances the flight by one communication step and returns the new sample; in
        closed loop the controller sets the rotor speeds from the outputs at t_k first."""
        with self._lock:
            if self._mode == CLOSED_LOOP:
                self._rpm = [float(n) for n in self.loop(self.stepper.time, self._outputs)]
            self._outputs = self.stepper.do_step(self._rpm)
            return self._record(self._outputs)

    def history(self, seconds: float | None = None) -> Trajectory:
        """The flight so far (at most HISTORY_SECONDS, or the last `seconds`) as a
        Trajectory, with the setpoints flown to (NaN in open loop)."""
        with self._lock:
            n = None if seconds is None else int(round(seconds / self.stepper.step)) + 1
            columns = self._history.columns(n)
        time_ = columns.pop("time")
        return Trajectory(time_, columns, dict(self.parameters), label="live")

    def _window(self) -> Trajectory:
        return self.history(PLOT_WINDOW)

    def draw(self) -> None:
        with self._lock:
            sample = self._history.last()
            count = self._history.count
            # The samples since the trail's last update (all of them after a reset).
            new = count - self._trail.seen if count >= self._trail.seen else count
            trail = self._trail.update(self._history.positions(new), count)
            paused = self._paused
            closed = self._mode == CLOSED_LOOP
            if closed:
                rpm = tuple(self._rpm)
                note = self._loop_markdown()
                flown = "PID catching" if self.loop.catching else self.loop.name
        self.scene.show(sample, trail)
        self.scene.settle_cameras()
        self.readouts.show(sample)
        after = self._u_from_fmu_after
        if after is not None and self.stepper.k > after:
            self._u_from_fmu_after = None
            self._show_fmu_controls(sample)
        now = time.monotonic()
        if now - self._plotted >= 1.0 / PLOT_RATE:
            self._plotted = now
            self.plots.set_runs([self._window()])
        state = "paused" if paused else f"running at {self.speed:g}× real time"
        mode = f"{CLOSED_LOOP} ({flown})" if closed else OPEN_LOOP
        self.status.content = f"t = {sample['time']:.2f} s · {state} · {mode}"
        if closed:
            self._show_rpm(rpm)
            self.loop_note.content = note
        if self.rerun_stream is not None:
            self.rerun_stream.log_sample(sample)

    def toggle_pause(self) -> None:
        with self._lock:
            self._paused = not self._paused
            self.pause_button.label = "Resume" if self._paused else "Pause"
        self.draw()

    @property
    def paused(self) -> bool:
        return self._paused

    def reset(self) -> None:
        """Back to t = 0 at the origin, level: in open loop with the initial rotor speeds,
        in closed loop holding the start (the controller reset, the setpoint there)."""
        with self._lock:
            self.stepper.reset()
            self._history.clear()
            self._outputs = self.stepper.outputs()
            if self._mode == OPEN_LOOP:
                self.set_rpm(self._initial_rpm)
            else:
                self._rpm = [self.hover] * 4  # until the controller's first command
                self._engage()
            self._record(self._outputs)
            self._anchor = None
        self.scene.look_at_vehicle(np.zeros(3))
        self.draw()

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="quadfmu-live", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        h = self.stepper.step
        self._anchor = None
        last_draw = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self._paused:
                self._anchor = None
                self._stop.wait(0.05)
                continue
            if self._anchor is None:
                self._anchor = (now, self.stepper.k)
            wall0, k0 = self._anchor
            due = wall0 + (self.stepper.k - k0) * h / self.speed
            if now >= due:
                if now - due > MAX_LAG:
                    self._anchor = (now, self.stepper.k)
                self.step_once()
            if now - last_draw >= 1.0 / DRAW_RATE:
                last_draw = now
                self.draw()
            if now < due:
                self._stop.wait(min(due - now, 1.0 / DRAW_RATE))

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.stepper.close()
