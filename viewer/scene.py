"""The viser scene: earth frame, ground grid, the '+' quadcopter, thrust arrows, trail, readouts.

Scene tree (names are stable; tests look them up):

    /earth                  E-frame axes at the origin (X red, Y green, Z blue, Z up)
    /earth/ground           ground grid in the X_E-Y_E plane
    /path                   the whole run, faint (playback only)
    /trail                  where the vehicle has been, up to now
    /vehicle                B-frame: position (X, Y, Z), attitude (qw, qx, qy, qz); body axes
    /vehicle/arm_x          arm through rotors 1 and 3 (along X_B)
    /vehicle/arm_y          arm through rotors 2 and 4 (along Y_B)
    /vehicle/hub            centre body
    /vehicle/rotor_i        rotor disc i = 1..4 at l·(direction in frames.ROTORS), coloured
                            by spin direction (frames.SPIN_COLOURS)
    /vehicle/rotor_i/spin   arc with an arrowhead showing the sense of rotation
    /vehicle/rotor_i/thrust arrow along Z_B, length proportional to f_i = b·ω_i²
    /vehicle/rotor_i/label  the rotor's number
    /hud                    time and attitude beside the vehicle (exports only)
    /lights/ambient         plain lighting (see _build)

Poses go straight from the run to viser: viser takes scalar-first quaternions (wxyz),
the FMU's order, so no conversion happens here.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping

import numpy as np
import viser

from .frames import CCW, CW, ROTORS, SPIN_COLOURS, SPIN_NAMES, rotor_positions_B
from .mixer import thrust_per_rotor
from .trajectory import CONTROLS, RPM

TRAIL_COLOUR = (200, 0, 160)  # magenta: stands out against the grid and the sky
PATH_COLOUR = (235, 190, 225)  # the same, faded
THRUST_COLOUR = (30, 170, 60)  # green
ARM_COLOUR = (60, 60, 70)

# For how long after a browser connects its camera is re-aimed until it shows the vehicle, s.
SETTLE_SECONDS = 20.0

# Most trail vertices sent per update: a long live flight is thinned to this many.
MAX_TRAIL_POINTS = 2000


def disc_mesh(radius: float, thickness: float, segments: int = 40):
    """Vertices and faces of a closed thin cylinder centred on the origin, axis along Z."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
    ring = np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
    top = np.column_stack([ring, np.full(segments, thickness / 2)])
    bottom = np.column_stack([ring, np.full(segments, -thickness / 2)])
    vertices = np.vstack([top, bottom, [[0, 0, thickness / 2]], [[0, 0, -thickness / 2]]])
    c_top, c_bottom = 2 * segments, 2 * segments + 1
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces.append((c_top, i, j))  # top, counter-clockwise seen from +Z
        faces.append((c_bottom, segments + j, segments + i))  # bottom, seen from -Z
        faces.append((i, segments + i, segments + j))  # side
        faces.append((i, segments + j, j))
    return vertices.astype(np.float32), np.asarray(faces, dtype=np.uint32)


def spin_arc(radius: float, spin: int, height: float, segments: int = 24) -> np.ndarray:
    """Line segments (N, 2, 3) of a 270° arc about Z with an arrowhead at its end, running
    counter-clockwise (seen from above) for spin = +1 and clockwise for spin = -1."""
    angles = spin * np.linspace(0.0, 1.5 * math.pi, segments + 1)
    pts = np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), np.full(angles.size, height)]
    )
    segs = [np.stack([pts[i], pts[i + 1]]) for i in range(segments)]
    tip = pts[-1]
    a = angles[-1]
    tangent = spin * np.array([-math.sin(a), math.cos(a), 0.0])
    radial = np.array([math.cos(a), math.sin(a), 0.0])
    size = 0.35 * radius
    for side in (+1, -1):
        segs.append(np.stack([tip, tip - size * tangent + side * 0.6 * size * radial]))
    return np.asarray(segs, dtype=np.float32)


def trail_segments(points: np.ndarray) -> np.ndarray:
    """(N-1, 2, 3) segments joining consecutive points; one degenerate segment for N < 2."""
    points = np.asarray(points, dtype=np.float32)
    if len(points) > MAX_TRAIL_POINTS:
        keep = np.unique(np.linspace(0, len(points) - 1, MAX_TRAIL_POINTS).astype(int))
        points = points[keep]
    if len(points) < 2:
        p = points[0] if len(points) else np.zeros(3, dtype=np.float32)
        return np.stack([p, p])[None]
    return np.stack([points[:-1], points[1:]], axis=1)


def _fmt(value: float | None, spec: str) -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, spec)


def readout_markdown(sample: Mapping[str, float]) -> str:
    """The readouts as a Markdown table: time, rotor speeds, U1..U4, position, attitude."""
    get = sample.get
    rpm = " · ".join(_fmt(get(n), ".1f") for n in RPM)
    torques = " · ".join(_fmt(get(n), ".3e") for n in CONTROLS[1:])
    position = " · ".join(_fmt(get(n), ".3f") for n in ("X", "Y", "Z"))
    attitude = " · ".join(
        _fmt(None if get(n) is None else math.degrees(get(n)), ".2f")
        for n in ("phi", "theta", "psi")
    )
    rows = [
        ("time", f"{_fmt(get('time'), '.2f')} s"),
        ("n1 · n2 · n3 · n4", f"{rpm} rpm"),
        ("U1", f"{_fmt(get('U1'), '.4f')} N"),
        ("U2 · U3 · U4", f"{torques} N·m"),
        ("X · Y · Z", f"{position} m"),
        ("φ · θ · ψ", f"{attitude} °"),
    ]
    lines = ["| | |", "|:--|--:|"] + [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines)


def hud_text(sample: Mapping[str, float]) -> str:
    """One line of the readouts for the label that follows the vehicle."""
    angles = " ".join(
        f"{sym} {math.degrees(sample[n]):+.1f}°"
        for sym, n in (("φ", "phi"), ("θ", "theta"), ("ψ", "psi"))
        if n in sample
    )
    return f"t = {sample.get('time', float('nan')):.2f} s  {angles}"


LEGEND = (
    f"Rotors: **orange** {', '.join(str(r.number) for r in ROTORS if r.spin == CCW)} "
    f"{SPIN_NAMES[CCW]}, **blue** {', '.join(str(r.number) for r in ROTORS if r.spin == CW)} "
    f"{SPIN_NAMES[CW]} (seen from above); 1 front on X_B, 4 left on Y_B. "
    "**Green** arrows: thrust b·ω² of each rotor (l long at m·g/4). "
    "**Magenta**: the trail. Axes: X red, Y green, Z blue (E-frame at the origin, "
    "B-frame on the vehicle)."
)


class QuadScene:
    """Builds the scene on a viser server and moves the vehicle to a sample.

    `arm_length` is l (m); `b` (N.s²) turns rotor speeds into thrusts for the arrows,
    which are drawn `thrust_scale` metres long per newton (by default an arrow is l long
    at the hover thrust m·g/4 when m and g are known). `hud` adds a label beside the
    vehicle with the time and attitude, for recordings that carry no GUI panel.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        parameters: Mapping[str, float],
        thrust_scale: float | None = None,
        hud: bool = False,
    ) -> None:
        self.server = server
        self.arm_length = float(parameters["l"])
        self.b = parameters.get("b")
        if thrust_scale is None:
            if "m" in parameters and "g" in parameters:
                hover_thrust = parameters["m"] * parameters["g"] / 4.0
            else:
                hover_thrust = 2.5  # N: a ~1 kg quadcopter's share per rotor
            thrust_scale = self.arm_length / hover_thrust
        self.thrust_scale = float(thrust_scale)
        self._lock = threading.Lock()
        self.follow = True
        self.camera_offset = np.array([-1.0, -1.8, 0.8]) * max(self.arm_length / 0.25, 0.4)
        self._last_position: np.ndarray | None = None
        self._placed: set[int] = set()  # browsers whose camera has been aimed once
        # browser -> {"since": connected (monotonic s), "aimed": last aim, "far": its last
        # report looked away from the vehicle}, while its camera settles
        self._settling: dict[int, dict] = {}
        self._build()
        self.hud = (
            server.scene.add_label("/hud", "", anchor="bottom-left", font_screen_scale=1.2)
            if hud
            else None
        )
        server.on_client_connect(self._on_connect)

    # -- construction -------------------------------------------------------------------
    def _build(self) -> None:
        scene, l = self.server.scene, self.arm_length  # noqa: E741
        scene.set_up_direction("+z")
        scene.world_axes.visible = False
        # Plain lights instead of viser's default image-based lighting: a software renderer
        # (a headless browser, CI) spends seconds prefiltering the HDRI before the first
        # frame, and shadows cost as much again.
        scene.configure_environment_map(hdri=None)
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.add_light_ambient("/lights/ambient", intensity=1.6)
        self.earth = scene.add_frame("/earth", axes_length=1.0, axes_radius=0.012)
        self.ground = scene.add_grid(
            "/earth/ground",
            width=40.0,
            height=40.0,
            plane="xy",
            cell_size=1.0,
            section_size=5.0,
            cell_color=(200, 200, 200),
            section_color=(150, 150, 150),
        )
        self.path = scene.add_line_segments(
            "/path",
            trail_segments(np.zeros((1, 3))),
            PATH_COLOUR,
            thickness=2.0,
            thickness_units="screen",
            visible=False,
        )
        self.trail = scene.add_line_segments(
            "/trail",
            trail_segments(np.zeros((1, 3))),
            TRAIL_COLOUR,
            thickness=4.0,
            thickness_units="screen",
        )
        self.vehicle = scene.add_frame("/vehicle", axes_length=1.6 * l, axes_radius=0.012)
        scene.add_box("/vehicle/arm_x", ARM_COLOUR, (2 * l, 0.025, 0.015))
        scene.add_box("/vehicle/arm_y", ARM_COLOUR, (0.025, 2 * l, 0.015))
        scene.add_box("/vehicle/hub", ARM_COLOUR, (0.3 * l, 0.3 * l, 0.12 * l))
        rotor_radius = 0.45 * l
        vertices, faces = disc_mesh(rotor_radius, 0.02 * l + 0.004)
        self.rotor_nodes = {}
        self.thrust_arrows = {}
        self.rotor_labels = {}
        for rotor, centre in zip(ROTORS, rotor_positions_B(l), strict=True):
            colour = SPIN_COLOURS[rotor.spin]
            name = f"/vehicle/rotor_{rotor.number}"
            self.rotor_nodes[rotor.number] = scene.add_mesh_simple(
                name, vertices, faces, color=colour, position=centre + (0.0, 0.0, 0.04 * l)
            )
            scene.add_line_segments(
                f"{name}/spin",
                spin_arc(0.75 * rotor_radius, rotor.spin, 0.03 * l),
                colour,
                thickness=0.006,
            )
            self.thrust_arrows[rotor.number] = scene.add_arrows(
                f"{name}/thrust",
                np.array([[[0, 0, 0], [0, 0, l]]], dtype=np.float32),
                THRUST_COLOUR,
                shaft_radius=0.012,
                head_radius=0.03,
                head_length=0.06,
                visible=False,
            )
            self.rotor_labels[rotor.number] = scene.add_label(
                f"{name}/label",
                str(rotor.number),
                position=(0.0, 0.0, 0.05 * l),
                anchor="bottom-center",
            )

    # -- updates ----------------------------------------------------------------------------
    def set_path(self, positions: np.ndarray | None) -> None:
        """Shows the whole run faintly (None hides it)."""
        if positions is None or len(positions) == 0:
            self.path.visible = False
            return
        self.path.points = trail_segments(positions)
        self.path.visible = True

    @property
    def position(self) -> np.ndarray | None:
        """Where the vehicle was last shown (E-frame, m), None before the first sample."""
        return self._last_position

    def frame_camera(self, positions: np.ndarray) -> None:
        """Points every camera, and that of browsers yet to connect, at the whole run,
        and stops following the vehicle."""
        positions = np.asarray(positions, dtype=float)
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        centre = (lo + hi) / 2.0
        extent = max(float(np.max(hi - lo)), 8.0 * self.arm_length)
        offset = np.array([-0.55, -1.0, 0.55]) * (1.1 * extent + 1.0)
        self.follow = False
        self.aim_initial_camera(centre, offset)
        for client in self.server.get_clients().values():
            self._aim(client, centre, offset)

    def look_at_vehicle(self, position) -> None:
        """Puts every camera at the default offset from the vehicle, and follows it."""
        position = np.asarray(position, dtype=float)
        self.follow = True
        self._placed.clear()
        self.aim_initial_camera(position, self.camera_offset)
        self._track(position)

    def aim_initial_camera(self, look_at, offset) -> None:
        look_at = np.asarray(look_at, dtype=float)
        camera = self.server.initial_camera
        camera.look_at = tuple(look_at)
        camera.position = tuple(look_at + offset)
        camera.up = (0.0, 0.0, 1.0)
        camera.fov = math.radians(50.0)

    @staticmethod
    def _aim(client: viser.ClientHandle, look_at: np.ndarray, offset: np.ndarray) -> bool:
        """Moves one browser's camera; False while it has not reported its camera yet."""
        try:
            with client.atomic():
                client.camera.position = look_at + offset
                client.camera.look_at = look_at
        except (AssertionError, ValueError):
            return False
        return True

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # Aim a new browser's camera at the vehicle now, even while nothing moves (a paused
        # run), and again whenever it reports looking elsewhere while it settles.
        client_id = client.client_id
        self._settling[client_id] = {"since": time.monotonic(), "aimed": -math.inf, "far": True}
        client.camera.on_update(lambda camera: self._on_camera_report(client_id, camera))
        self.settle_cameras()

    def _on_camera_report(self, client_id: int, camera) -> None:
        state = self._settling.get(client_id)
        if state is not None and self._last_position is not None:
            distance = np.linalg.norm(camera.look_at - self._last_position)
            state["far"] = bool(distance >= 2.0 * self.arm_length)

    def settle_cameras(self) -> None:
        """For SETTLE_SECONDS after a browser connects, aims its camera at the vehicle
        whenever the camera it reports looks elsewhere: a page still setting up its own
        initial camera (seconds, on a software renderer) can overwrite the first aim.
        Called on connect and by the playback and live loops every frame."""
        if not self._settling:
            return
        now = time.monotonic()
        clients = self.server.get_clients()
        for client_id, state in list(self._settling.items()):
            client = clients.get(client_id)
            if client is None or not self.follow or now - state["since"] > SETTLE_SECONDS:
                self._settling.pop(client_id, None)
            elif state["far"] and self._last_position is not None and now - state["aimed"] > 0.5:
                if self._aim(client, self._last_position, self.camera_offset):
                    state["aimed"] = now
                    state["far"] = False  # until the browser reports otherwise
                    self._placed.add(client_id)

    def _track(self, position: np.ndarray) -> None:
        """Keeps every camera looking at the vehicle from where its user put it: the
        camera's offset from its target (the user's orbit and zoom) is kept, the target
        moves with the vehicle. A browser seen for the first time gets the default offset."""
        self._last_position = position
        if not self.follow:
            return
        for client_id, client in self.server.get_clients().items():
            if client_id in self._placed:
                try:
                    offset = client.camera.position - client.camera.look_at
                except AssertionError:
                    continue
                self._aim(client, position, offset)
            elif self._aim(client, position, self.camera_offset):
                self._placed.add(client_id)

    def show(self, sample: Mapping[str, float], trail: np.ndarray | None = None) -> None:
        """Moves the vehicle to one sample (a mapping of output names to values)."""
        position = np.array([sample["X"], sample["Y"], sample["Z"]], dtype=float)
        wxyz = np.array([sample["qw"], sample["qx"], sample["qy"], sample["qz"]], dtype=float)
        wxyz /= np.linalg.norm(wxyz)
        rpm = [sample.get(n) for n in RPM]
        with self._lock, self.server.atomic():
            self.vehicle.position = position
            self.vehicle.wxyz = wxyz
            if self.b is not None and all(n is not None for n in rpm):
                for number, f in zip((1, 2, 3, 4), thrust_per_rotor(rpm, self.b), strict=True):
                    arrow = self.thrust_arrows[number]
                    length = max(float(f) * self.thrust_scale, 1e-4)
                    arrow.points = np.array([[[0, 0, 0], [0, 0, length]]], dtype=np.float32)
                    arrow.visible = True
            else:
                for arrow in self.thrust_arrows.values():
                    arrow.visible = False
            if trail is not None:
                self.trail.points = trail_segments(trail)
            if self.hud is not None:
                self.hud.position = position + (0.0, 0.0, 2.0 * self.arm_length)
                self.hud.text = hud_text(sample)
        self._track(position)


def add_view_controls(server: viser.ViserServer, scene: QuadScene, positions=None) -> None:
    """GUI: follow the vehicle (on by default), and, for a finished run, a whole-run view."""
    with server.gui.add_folder("View"):
        follow = server.gui.add_checkbox("follow vehicle", initial_value=scene.follow)

        def _follow(event) -> None:
            if event.target.value and scene.position is not None:
                scene.look_at_vehicle(scene.position)
            else:
                scene.follow = bool(event.target.value)

        follow.on_update(_follow)
        if positions is not None:
            whole = server.gui.add_button("show the whole run")

            def _whole(_) -> None:
                scene.frame_camera(positions)
                follow.value = False

            whole.on_click(_whole)
        server.gui.add_markdown(LEGEND)


class Readouts:
    """The GUI panel's readouts (time, four rpm, U1..U4, position, roll/pitch/yaw in °)."""

    def __init__(self, server: viser.ViserServer) -> None:
        with server.gui.add_folder("Readouts"):
            self.markdown = server.gui.add_markdown(readout_markdown({}))

    def show(self, sample: Mapping[str, float]) -> None:
        self.markdown.content = readout_markdown(sample)
