"""Live flight: the FMU stepping in real time inside the server, flown from the GUI.

fmpy's FMU2Slave runs the co-simulation FMU; a background thread calls doStep every
communication step h at wall-clock pace (times `speed`), with the rotor speeds the GUI
sliders hold at that moment. Time is t_k = k·h, never accumulated. The mixer turns
U1..U4 into rotor speeds by the paper's equations (viewer.mixer), so a user can set a
pure roll, pitch or yaw torque and watch the paper's four basic movements.

All connected browsers share one flight: the GUI and scene live on the server.
"""

from __future__ import annotations

import collections
import math
import shutil
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser

from .mixer import controls_from_rpm, rpm_from_controls
from .scene import QuadScene, Readouts, add_view_controls
from .trajectory import NAMES, RPM, Trajectory, hover_rpm

DRAW_RATE = 30.0  # frames per second sent to the browsers
HISTORY_SECONDS = 120.0  # simulated seconds of history kept for the trail
# The rotor speed sliders reach MAX_RPM, or twice the hover speed for a small vehicle that
# hovers faster (the crazyflie2 set hovers at 17 785 rpm), rpm.
MAX_RPM = 8000.0
# If the stepping thread falls this far behind the wall clock (a slow machine, a paused
# debugger), it drops the backlog instead of racing to catch up, s.
MAX_LAG = 0.5

CASE_RPM = {
    "1": (3760.0, 3760.0, 3760.0, 3760.0),
    "2": (3760.0, 3759.0, 3760.0, 3761.0),
    "3": (3759.0, 3760.0, 3761.0, 3760.0),
    "4": (3759.0, 3761.0, 3759.0, 3761.0),
}


def _paper_cases() -> dict[str, tuple[float, float, float, float]]:
    """Table 1 from quadfmu.paper where it is importable, else the same numbers here."""
    try:
        from quadfmu.paper import CASES
    except ImportError:
        return dict(CASE_RPM)
    return {str(k): tuple(float(x) for x in v) for k, v in CASES.items()}


class FmuStepper:
    """One FMU2Slave instance with the rotor speeds as inputs and every output read back."""

    def __init__(
        self,
        *,
        parameters: Mapping[str, float],
        step: float = 0.01,
        fmu_path: str | Path | None = None,
    ) -> None:
        import fmpy
        from fmpy.fmi2 import FMU2Slave

        from quadfmu.fmu import ensure_fmu

        if not step > 0:
            raise ValueError(f"communication step must be positive, got {step}")
        self.step = float(step)
        fmu = str(ensure_fmu(fmu_path))
        self._md = fmpy.read_model_description(fmu)
        self._tmpdir = tempfile.mkdtemp(prefix="quadfmu-live-")
        unzipdir = fmpy.extract(fmu, unzipdir=self._tmpdir)
        variables = {v.name: v for v in self._md.modelVariables}
        self._input_vrs = [variables[n].valueReference for n in RPM]
        self.output_names = [n for n in NAMES if n in variables and n not in RPM]
        self._output_vrs = [variables[n].valueReference for n in self.output_names]
        self._parameters = {
            variables[k].valueReference: float(v)
            for k, v in parameters.items()
            if k in variables
            and variables[k].causality == "parameter"
            and variables[k].type == "Real"
        }
        self._fmu = FMU2Slave(
            guid=self._md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=self._md.coSimulation.modelIdentifier,
            instanceName="quadfmu-live",
        )
        self._fmu.instantiate()
        self.k = 0
        self._initialise()

    def _initialise(self) -> None:
        fmu = self._fmu
        if self._parameters:
            fmu.setReal(list(self._parameters), list(self._parameters.values()))
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self.k = 0

    @property
    def time(self) -> float:
        return self.k * self.step

    def outputs(self) -> dict[str, float]:
        values = self._fmu.getReal(self._output_vrs)
        return dict(zip(self.output_names, values, strict=True))

    def do_step(self, rpm) -> dict[str, float]:
        """One communication step from t_k to t_(k+1) with rotor speeds rpm."""
        self._fmu.setReal(self._input_vrs, [float(n) for n in rpm])
        self._fmu.doStep(
            currentCommunicationPoint=self.k * self.step, communicationStepSize=self.step
        )
        self.k += 1
        return self.outputs()

    def reset(self) -> None:
        self._fmu.reset()
        self._initialise()

    def close(self) -> None:
        try:
            self._fmu.terminate()
            self._fmu.freeInstance()
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)


class LiveFlight:
    """Real-time flight of the FMU with GUI sliders for n1..n4 and a U1..U4 mixer."""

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
        self.hover = hover_rpm(self.parameters)
        self.max_rpm = max(MAX_RPM, 1000.0 * math.ceil(2.0 * self.hover / 1000.0))
        self._initial_rpm = tuple(float(n) for n in (rpm or (self.hover,) * 4))
        self._rpm = list(self._initial_rpm)
        self.stepper = FmuStepper(parameters=self.parameters, step=step, fmu_path=fmu_path)
        self._lock = threading.RLock()
        self._syncing = False
        self._paused = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._anchor: tuple[float, int] | None = None  # (wall time, step) the pace counts from
        self._history: collections.deque[dict[str, float]] = collections.deque(
            maxlen=int(HISTORY_SECONDS / step) + 1
        )
        self._record(self.stepper.outputs())
        self._build_gui()
        self.scene.look_at_vehicle(np.zeros(3))
        self.draw()

    # -- GUI ------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        b, l, d = (self.parameters[k] for k in ("b", "l", "d"))  # noqa: E741
        with gui.add_folder("Live flight"):
            self.status = gui.add_markdown("")
            self.pause_button = gui.add_button("Pause")
            self.reset_button = gui.add_button("Reset")
            self.case_buttons = gui.add_button_group("Table 1 case", ("1", "2", "3", "4"))
            self.hover_button = gui.add_button(f"Hover ({self.hover:.1f} rpm)")
        with gui.add_folder("Rotor speeds n1..n4 [rpm]"):
            self.rpm_sliders = [
                gui.add_slider(
                    f"n{i + 1}", min=0.0, max=self.max_rpm, step=0.5, initial_value=self._rpm[i]
                )
                for i in range(4)
            ]
        U = controls_from_rpm(self._rpm, b=b, l=l, d=d)
        u1_max = float(math.ceil(controls_from_rpm([self.max_rpm] * 4, b=b, l=l, d=d)[0]))
        with gui.add_folder("Mixer U1..U4 (eqs. 16, 18-20)"):
            self.u_sliders = [
                gui.add_slider("U1 [N]", min=0.0, max=u1_max, step=1e-3, initial_value=U[0]),
                gui.add_slider("U2 [N·m]", min=-0.05, max=0.05, step=1e-5, initial_value=U[1]),
                gui.add_slider("U3 [N·m]", min=-0.05, max=0.05, step=1e-5, initial_value=U[2]),
                gui.add_slider("U4 [N·m]", min=-0.01, max=0.01, step=1e-6, initial_value=U[3]),
            ]
            self.mixer_note = gui.add_markdown("")
        self.readouts = Readouts(self.server)
        add_view_controls(self.server, self.scene)

        self.pause_button.on_click(lambda _: self.toggle_pause())
        self.reset_button.on_click(lambda _: self.reset())
        self.hover_button.on_click(lambda _: self.set_rpm((self.hover,) * 4))
        self.case_buttons.on_click(lambda e: self.set_rpm(_paper_cases()[e.target.value]))
        for slider in self.rpm_sliders:
            slider.on_update(lambda _: self._on_rpm_slider())
        for slider in self.u_sliders:
            slider.on_update(lambda _: self._on_mixer_slider())

    def _on_rpm_slider(self) -> None:
        if self._syncing:
            return
        self.set_rpm(tuple(float(s.value) for s in self.rpm_sliders))

    def _on_mixer_slider(self) -> None:
        if self._syncing:
            return
        p = self.parameters
        mix = rpm_from_controls(
            [float(s.value) for s in self.u_sliders], b=p["b"], l=p["l"], d=p["d"]
        )
        if mix.feasible:
            self.mixer_note.content = ""
        else:
            rotors = [str(i + 1) for i, w2 in enumerate(mix.omega_squared) if w2 < 0]
            self.mixer_note.content = (
                f"**Not reachable:** rotor {', '.join(rotors)} would need ω² < 0; set to 0 rpm."
            )
        self.set_rpm(tuple(min(n, self.max_rpm) for n in mix.rpm), from_mixer=True)

    def set_rpm(self, rpm, *, from_mixer: bool = False) -> None:
        """The rotor speeds used from the next step on; the sliders follow."""
        rpm = [float(n) for n in rpm]
        top = self.max_rpm
        if len(rpm) != 4 or not all(0.0 <= n <= top and math.isfinite(n) for n in rpm):
            raise ValueError(f"four rotor speeds in [0, {top:g}] rpm expected, got {rpm}")
        with self._lock:
            self._rpm = rpm
            self._syncing = True
            try:
                for slider, n in zip(self.rpm_sliders, rpm, strict=True):
                    slider.value = n
                if not from_mixer:
                    p = self.parameters
                    U = controls_from_rpm(rpm, b=p["b"], l=p["l"], d=p["d"])
                    for slider, u in zip(self.u_sliders, U, strict=True):
                        slider.value = float(np.clip(u, slider.min, slider.max))
                    self.mixer_note.content = ""
            finally:
                self._syncing = False

    @property
    def rpm(self) -> tuple[float, float, float, float]:
        return tuple(self._rpm)

    # -- stepping -------------------------------------------------------------------------
    def _record(self, outputs: Mapping[str, float]) -> dict[str, float]:
        sample = dict(outputs)
        sample["time"] = self.stepper.time
        for name, n in zip(RPM, self._rpm, strict=True):
            sample[name] = n
        self._history.append(sample)
        return sample

    def step_once(self) -> dict[str, float]:
        """Advances the flight by one communication step and returns the new sample."""
        with self._lock:
            outputs = self.stepper.do_step(self._rpm)
            return self._record(outputs)

    def history(self) -> Trajectory:
        """The flight so far (at most HISTORY_SECONDS) as a Trajectory."""
        with self._lock:
            samples = list(self._history)
        names = [n for n in samples[-1] if n != "time"]
        return Trajectory(
            np.array([s["time"] for s in samples]),
            {n: np.array([s[n] for s in samples]) for n in names},
            dict(self.parameters),
            label="live",
        )

    def draw(self) -> None:
        with self._lock:
            sample = dict(self._history[-1])
            trail = np.array([[s["X"], s["Y"], s["Z"]] for s in self._history])
            paused = self._paused
        self.scene.show(sample, trail)
        self.scene.settle_cameras()
        self.readouts.show(sample)
        state = "paused" if paused else f"running at {self.speed:g}× real time"
        self.status.content = f"t = {sample['time']:.2f} s · {state}"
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
        """Back to t = 0 at the origin, level, with the initial rotor speeds."""
        with self._lock:
            self.stepper.reset()
            self._history.clear()
            self.set_rpm(self._initial_rpm)
            self._record(self.stepper.outputs())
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
