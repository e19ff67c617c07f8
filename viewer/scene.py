"""The viser scene: earth frame, ground grid, the quadcopter, thrust arrows, trails, view controls.

Scene tree (names are stable; tests look them up):

    /earth                  E-frame axes at the origin (X red, Y green, Z blue, Z up)
    /earth/ground           ground grid in the X_E-Y_E plane
    /path                   the whole run, faint (playback only)
    /trail                  where the vehicle has been, up to now
    /trail/tip              its newest part, the only part re-sent every frame
    /vehicle                B-frame: position (X, Y, Z), attitude (qw, qx, qy, qz); body axes
    /vehicle/body           arms along X_B and Y_B ('+'; the diagonals for the 'X'
                            configuration), the hub and the rotor discs at
                            frames.rotor_positions_B, the discs coloured by spin
                            direction (frames.SPIN_COLOURS), on each an arc with an
                            arrowhead showing the sense of rotation: one mesh, vertex-coloured
    /vehicle/thrust         four arrows along Z_B from the discs, lengths proportional to
                            f_i = b·ω_i²
    /vehicle/rotor_i        the number of rotor i = 1..4, above its disc
    /hud                    time and attitude beside the vehicle (exports only)
    /lights/ambient         plain lighting (see _build)
    /vehicle_k, /trail_k, /path_k   the k-th run of a comparison (k = 2, 3, ...), the same
                            parts, its arms and trail in its own colour; /vehicle_k/name
                            its label
    /estimate, /estimate_k  the estimated vehicle (a run of the GNC system: its estimator's
                            pose estimator.X .. estimator.qz), a ghost: its B-frame, and
    /estimate/body          the body mesh translucent (GHOST_OPACITY), arms in the run's
                            colour
    /sweep/run_r            one thin trail per kept trajectory of a sweep (viewer.sweep_view)

Each part is one node and one draw call however many pieces it has: a software-rendered
browser pays per call and per node (docs/viewer.md, "Playback smoothness"). Per frame only
the B-frames' poses, the thrust arrows and the trail's tip change.

Poses go straight from the run to viser: viser takes scalar-first quaternions (wxyz),
the FMU's order, so no conversion happens here.

The scene is put together here from modules of one concept each: meshes (the body and the
ground grid as vertex-coloured meshes), gltf (their encoding), trails (decimated trails),
thrust (the arrows' lengths), readouts (the label's text; the panel's table), cameras
(where the browsers look).
"""

from __future__ import annotations

import numbers
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import viser

from .cameras import Cameras, pixel_size
from .frames import (
    CCW,
    CW,
    GHOST_OPACITY,
    PLUS,
    ROTORS,
    SPIN_NAMES,
    arm_turn,
    rotor_positions_B,
)
from .gltf import glb
from .meshes import body_glb, ground_grid_mesh
from .readouts import hud_text
from .series import hex_colour, run_colour
from .thrust import rotor_thrusts, shown_rpm
from .trails import MAX_PATH_POINTS, Trail, decimate, polyline_segments, trail_segments
from .trajectory import ESTIMATE_POSITION, ESTIMATE_QUATERNION

TRAIL_COLOUR = (200, 0, 160)  # magenta: stands out against the grid and the sky
PATH_COLOUR = (235, 190, 225)  # the same, faded
THRUST_COLOUR = (30, 170, 60)  # green
ARM_COLOUR = (60, 60, 70)


LEGEND = (
    f"Rotors: **orange** {', '.join(str(r.number) for r in ROTORS if r.spin == CCW)} "
    f"{SPIN_NAMES[CCW]}, **blue** {', '.join(str(r.number) for r in ROTORS if r.spin == CW)} "
    f"{SPIN_NAMES[CW]} (seen from above); 1 front on X_B, 4 left on Y_B. "
    "**Green** arrows: thrust b·ω² of each rotor (l long at m·g/4). "
    "**Magenta**: the trail. Axes: X red, Y green, Z blue (E-frame at the origin, "
    "B-frame on the vehicle)."
)
# For compared runs and sweep fans the trails carry the runs' colours (see Runs, Sweep).
LEGEND_RUNS = LEGEND.replace("**Magenta**: the trail.", "Trails in each run's colour.")
LEGEND_GHOST = ("**Translucent** vehicle: where the estimator (QuadEstimator) puts it, its "
                "arms in the run's colour.")


def _faded(rgb) -> tuple[int, int, int]:
    """The colour mixed 70 % with white: the whole run's path behind the trail."""
    return tuple(int(round(255 - 0.3 * (255 - c))) for c in rgb)


@dataclass
class VehicleNodes:
    """The scene nodes of one vehicle: its B-frame, trail, whole path and parts."""

    frame: object
    trail: object
    path: object
    body: object = None  # arms, hub, rotor discs and spin arcs: one mesh (body_glb)
    thrust: object = None  # the four thrust arrows: one arrows object
    rotor_labels: dict = field(default_factory=dict)
    name_label: object = None
    trail_of: Trail | None = None  # the run's trail by sample (playback), see set_path
    tip: object = None  # the trail's newest part (Trail.split); `trail` holds the rest
    head_length: int | None = None  # vertices in `trail` while it holds a Trail's head
    ghost: object = None  # the estimated vehicle's B-frame (its body a translucent mesh)


# Scene nodes per vehicle: B-frame, body (with the spin arcs), thrust arrows, four rotor labels,
# trail (and its tip) and path (and a name label when runs are compared).
NODES_PER_VEHICLE = 10
NODES_PER_GHOST = 2  # the estimated vehicle's B-frame and its body


class QuadScene:
    """Builds the scene on a viser server and moves the vehicle to a sample.

    `arm_length` is l (m); `b` (N.s²) turns rotor speeds into thrusts for the arrows,
    which are drawn `thrust_scale` metres long per newton (by default an arrow is l long
    at the hover thrust m·g/4 when m and g are known). `hud` adds a label beside the
    vehicle with the time and attitude, for recordings that carry no GUI panel. `estimates[k]`
    says that run k carries an estimated pose (Trajectory.has_estimate): its ghost is drawn
    there.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        parameters: Mapping[str, float],
        thrust_scale: float | None = None,
        hud: bool = False,
        labels: list[str] | None = None,
        estimates: list[bool] | None = None,
    ) -> None:
        self.server = server
        self.labels = list(labels or [""])
        self.estimates = list(estimates or [False] * len(self.labels))
        if len(self.estimates) != len(self.labels):
            raise ValueError(f"{len(self.estimates)} estimates for {len(self.labels)} runs")
        self.fan = False  # a sweep's fan is drawn (viewer.sweep_view.draw_fan)
        self.runs = len(self.labels)
        self.colours = [TRAIL_COLOUR if self.runs == 1 else run_colour(k)
                        for k in range(self.runs)]
        self.arm_length = float(parameters["l"])
        self.configuration = int(parameters.get("configuration", PLUS))
        arm_turn(self.configuration)  # a configuration the FMU does not know: refused here
        self.b = parameters.get("b")
        if thrust_scale is None:
            if "m" in parameters and "g" in parameters:
                hover_thrust = parameters["m"] * parameters["g"] / 4.0
            else:
                hover_thrust = 2.5  # N: a ~1 kg quadcopter's share per rotor
            thrust_scale = self.arm_length / hover_thrust
        self.thrust_scale = float(thrust_scale)
        self._lock = threading.Lock()
        self.cameras = Cameras(server, self.arm_length)
        # Trails and paths are decimated to half a pixel at the camera's default distance
        # from the vehicle in a view 800 px high (fov 50°): what the screen can show.
        self.trail_tolerance = 0.5 * pixel_size(float(np.linalg.norm(self.cameras.offset)))
        self._build()
        self.hud = (
            server.scene.add_label("/hud", "", anchor="bottom-left", font_screen_scale=1.2)
            if hud
            else None
        )
        server.on_client_connect(self.cameras.on_connect)

    # -- construction -------------------------------------------------------------------
    def _build(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        scene.world_axes.visible = False
        # Plain lights instead of viser's default image-based lighting: a software renderer
        # (a headless browser, CI) spends seconds prefiltering the HDRI before the first
        # frame, and shadows cost as much again.
        scene.configure_environment_map(hdri=None)
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.add_light_ambient("/lights/ambient", intensity=1.6)
        self.earth = scene.add_frame("/earth", axes_length=1.0, axes_radius=0.012)
        # The ground grid as thin lines, not viser's grid, whose shader runs on every pixel
        # of the ground plane: in a software renderer that plane cost more than all the
        # rest of the scene (docs/viewer.md, "Playback smoothness").
        self.ground = scene.add_glb("/earth/ground", glb(*ground_grid_mesh(), lit=False),
                                    cast_shadow=False, receive_shadow=False)
        self.vehicles: list[VehicleNodes] = []
        for k in range(self.runs):
            self.vehicles.append(self._add_vehicle(k))
        first = self.vehicles[0]
        self.vehicle, self.trail, self.path = first.frame, first.trail, first.path
        self.thrust = first.thrust
        self.rotor_labels = first.rotor_labels

    def _add_vehicle(self, k: int) -> VehicleNodes:
        """The k-th vehicle (0: /vehicle, /trail, /path; then /vehicle_2, ...). One run
        keeps the grey arms and magenta trail; compared runs each get their colour on both.
        Each part that does not move on its own is one node drawn in one call: the solid
        parts and spin arcs one mesh with vertex colours, the thrust arrows one arrows
        object; per frame only the B-frame's pose, the arrows and the trail's tip change."""
        scene, l = self.server.scene, self.arm_length  # noqa: E741
        suffix = "" if k == 0 else f"_{k + 1}"
        colour = self.colours[k]
        arms = ARM_COLOUR if self.runs == 1 else colour
        def empty_line(name, line_colour, thickness, **options):
            # A line of one point, filled as the run plays; thickness in screen pixels.
            return scene.add_line_segments(name, polyline_segments(np.zeros((1, 3))),
                                           line_colour, thickness=thickness,
                                           thickness_units="screen", **options)

        path = empty_line(f"/path{suffix}", PATH_COLOUR if self.runs == 1 else _faded(colour),
                          2.0, visible=False)
        trail = empty_line(f"/trail{suffix}", colour, 4.0)
        tip = empty_line(f"/trail{suffix}/tip", colour, 4.0)
        root = f"/vehicle{suffix}"
        frame = scene.add_frame(root, axes_length=1.6 * l, axes_radius=0.012)
        nodes = VehicleNodes(frame, trail, path, tip=tip)
        nodes.body = scene.add_glb(f"{root}/body", body_glb(l, arms, self.configuration),
                                   cast_shadow=False,
                                   receive_shadow=False)
        nodes.thrust = scene.add_arrows(
            f"{root}/thrust",
            self._thrust_points(np.zeros(4)),
            THRUST_COLOUR,
            shaft_radius=0.012,
            head_radius=0.03,
            head_length=0.06,
            visible=False,
        )
        for rotor, centre in zip(ROTORS, rotor_positions_B(l, self.configuration),
                                 strict=True):
            nodes.rotor_labels[rotor.number] = scene.add_label(
                f"{root}/rotor_{rotor.number}",
                str(rotor.number),
                position=centre + (0.0, 0.0, 0.09 * l),
                anchor="bottom-center",
            )
        if self.runs > 1:
            nodes.name_label = scene.add_label(
                f"{root}/name", self.labels[k], position=(0.0, 0.0, 1.2 * l),
                anchor="bottom-center",
            )
        if self.estimates[k]:
            nodes.ghost = scene.add_frame(f"/estimate{suffix}", show_axes=False)
            scene.add_glb(f"/estimate{suffix}/body",
                          body_glb(l, colour, self.configuration, opacity=GHOST_OPACITY),
                          cast_shadow=False, receive_shadow=False)
        return nodes

    def _thrust_points(self, lengths) -> np.ndarray:
        """The four thrust arrows (4, 2, 3) in the B-frame: from each rotor's disc along
        Z_B, `lengths` (m) long."""
        base = (rotor_positions_B(self.arm_length, self.configuration)
                + (0.0, 0.0, 0.04 * self.arm_length))
        tips = base + np.column_stack([np.zeros((4, 2)), np.maximum(lengths, 1e-4)])
        return np.stack([base, tips], axis=1).astype(np.float32)

    # -- updates ----------------------------------------------------------------------------
    def set_path(self, positions: np.ndarray | None, vehicle: int = 0) -> None:
        """Shows a run's whole path faintly (None hides it), decimated to what the screen
        shows (trail_tolerance; coarser past MAX_PATH_POINTS), and keeps it for the trail
        of each sample (`show_all`)."""
        nodes = self.vehicles[vehicle]
        if positions is None or len(positions) == 0:
            nodes.path.visible = False
            nodes.trail_of = None
            return
        nodes.trail_of = Trail(positions, self.trail_tolerance)
        nodes.head_length = None
        kept = nodes.trail_of.kept
        tolerance = self.trail_tolerance
        while len(kept) > MAX_PATH_POINTS:  # a long run: coarser, as it is seen whole
            tolerance *= 2.0
            kept = decimate(positions, tolerance)
        nodes.path.points = polyline_segments(np.asarray(positions)[kept])
        nodes.path.visible = True

    # -- cameras (Cameras: following the vehicle, or framing a whole run) -----------------
    @property
    def follow(self) -> bool:
        """Whether the cameras follow the vehicle."""
        return self.cameras.follow

    @follow.setter
    def follow(self, value: bool) -> None:
        self.cameras.follow = bool(value)

    @property
    def position(self) -> np.ndarray | None:
        """Where the vehicle was last shown (E-frame, m), None before the first sample."""
        return self.cameras.position

    @property
    def camera_offset(self) -> np.ndarray:
        """The default camera position from the vehicle, m."""
        return self.cameras.offset

    def frame_camera(self, positions: np.ndarray) -> None:
        """Points every camera at the whole run, and stops following the vehicle."""
        self.cameras.frame(positions)

    def look_at_vehicle(self, position) -> None:
        """Puts every camera at the default offset from the vehicle, and follows it."""
        self.cameras.look_at_vehicle(position)

    def settle_cameras(self) -> None:
        """Re-aims the cameras of browsers that connected lately (Cameras.settle)."""
        self.cameras.settle()

    def show(self, sample: Mapping[str, float], trail: np.ndarray | None = None) -> None:
        """Moves the vehicle to one sample (a mapping of output names to values)."""
        self.show_all([sample], [trail])

    def show_all(self, samples, trails) -> None:
        """Moves vehicle k to samples[k] with trail trails[k], all in one message to the
        browsers; the cameras follow the first. A trail is the index of the sample in the
        path given to `set_path` (its decimated trail to there), or the points so far (as
        given: see GrowingTrail; thinned to MAX_TRAIL_POINTS), or None (unchanged)."""
        with self._lock, self.server.atomic():
            for nodes, sample, trail in zip(self.vehicles, samples, trails, strict=False):
                self._place(nodes, sample, trail)
        self.cameras.track(np.array([samples[0][n] for n in ("X", "Y", "Z")],
                                    dtype=float))

    def _place(self, nodes: VehicleNodes, sample: Mapping[str, float], trail) -> None:
        position = np.array([sample["X"], sample["Y"], sample["Z"]], dtype=float)
        wxyz = np.array([sample["qw"], sample["qx"], sample["qy"], sample["qz"]], dtype=float)
        wxyz /= np.linalg.norm(wxyz)
        nodes.frame.position = position
        nodes.frame.wxyz = wxyz
        if nodes.ghost is not None:
            nodes.ghost.position = np.array([sample[n] for n in ESTIMATE_POSITION], dtype=float)
            estimate = np.array([sample[n] for n in ESTIMATE_QUATERNION], dtype=float)
            nodes.ghost.wxyz = estimate / np.linalg.norm(estimate)
        rpm = shown_rpm(sample)
        if self.b is not None and rpm is not None:
            nodes.thrust.points = self._thrust_points(
                rotor_thrusts(rpm, self.b) * self.thrust_scale)
            nodes.thrust.visible = True
        else:
            nodes.thrust.visible = False
        if trail is not None:
            if isinstance(trail, numbers.Integral):
                head, tip = nodes.trail_of.split(int(trail))
                if nodes.head_length != len(head):  # a chunk more or less: re-sent
                    nodes.head_length = len(head)
                    nodes.trail.points = polyline_segments(head)
                nodes.tip.points = polyline_segments(tip)
            else:
                nodes.head_length = None
                nodes.trail.points = trail_segments(trail)
                nodes.tip.points = polyline_segments(np.asarray(trail, np.float32)[-1:])
        if self.hud is not None and nodes is self.vehicles[0]:
            self.hud.position = position + (0.0, 0.0, 2.0 * self.arm_length)
            self.hud.text = hud_text(sample)

    def legend_markdown(self) -> str:
        """The runs of a comparison, each in its colour (empty for one run)."""
        if self.runs == 1:
            return ""
        rows = [f'<span style="color:{hex_colour(c)}">■■</span> {label}'
                for c, label in zip(self.colours, self.labels, strict=True)]
        return "**Runs**  \n" + "  \n".join(rows)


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
        server.gui.add_markdown(LEGEND if scene.runs == 1 and not scene.fan else LEGEND_RUNS)
        if any(scene.estimates):
            server.gui.add_markdown(LEGEND_GHOST)
