"""The viser scene: earth frame, ground grid, the '+' quadcopter, thrust arrows, trail, readouts.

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
    /sweep/run_r            one thin trail per kept trajectory of a sweep (viewer.sweep_view)

Each part is one node and one draw call however many pieces it has: a software-rendered
browser pays per call and per node (docs/viewer.md, "Playback smoothness"). Per frame only
the B-frames' poses, the thrust arrows and the trail's tip change.

Poses go straight from the run to viser: viser takes scalar-first quaternions (wxyz),
the FMU's order, so no conversion happens here.
"""

from __future__ import annotations

import json
import math
import numbers
import struct
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import viser

from quadfmu.model.vehicle import RPM_PER_RAD_S

from .frames import (
    CCW,
    CW,
    PLUS,
    ROTORS,
    SPIN_COLOURS,
    SPIN_NAMES,
    arm_turn,
    rotor_positions_B,
    turn_about_z,
)
from .series import hex_colour, run_colour
from .trajectory import CONTROLS, RPM, THROTTLE

# The rotor speeds the thrust arrows are drawn from: the rotors' own where the model has
# rotor lag (n_i_actual), else the commanded ones.
ACTUAL_RPM = ("n1_actual", "n2_actual", "n3_actual", "n4_actual")

TRAIL_COLOUR = (200, 0, 160)  # magenta: stands out against the grid and the sky
PATH_COLOUR = (235, 190, 225)  # the same, faded
THRUST_COLOUR = (30, 170, 60)  # green
ARM_COLOUR = (60, 60, 70)

# For how long after a browser connects its camera is re-aimed until it shows the vehicle, s.
SETTLE_SECONDS = 20.0

# Most trail vertices sent per update: a long live flight is thinned to this many.
MAX_TRAIL_POINTS = 2000
# Most vertices of a run's faint whole path: a run longer than that at half a pixel (a
# tumbling flight of minutes, kilometres long) is decimated to a coarser tolerance, the
# smallest power of two times the trail's that keeps this many at most. Thousands of
# segments, most of them far off and overdrawing each other, cost a software renderer
# more than the rest of the scene.
MAX_PATH_POINTS = 200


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


def box_mesh(size, centre=(0.0, 0.0, 0.0)):
    """Vertices and faces (outward, counter-clockwise) of an axis-aligned box."""
    half = np.asarray(size, dtype=float) / 2.0
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    vertices = corners * half + np.asarray(centre, dtype=float)
    # corner index = 4·(x > 0) + 2·(y > 0) + (z > 0)
    quads = ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3))
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    return vertices.astype(np.float32), np.asarray(faces, dtype=np.uint32)


# Segments of a rotor disc: 16 keep it round at any size it is drawn at in the viewer
# (a disc of 0.1 m seen from 2 m is ~40 px across; 16 sides differ from a circle by 2 %).
DISC_SEGMENTS = 16


SPIN_STRIP_WIDTH = 0.006  # m: the spin arcs' width


def strip_triangles(segments: np.ndarray, width: float) -> np.ndarray:
    """Flat strips `width` wide in the X-Y plane along segments (N, 2, 3), two triangles
    each facing +Z, as (6·N, 3) vertices."""
    p, q = segments[:, 0], segments[:, 1]
    d = q - p
    n = np.column_stack([-d[:, 1], d[:, 0], np.zeros(len(d))])
    n *= (width / 2) / np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]
    return np.stack([p - n, q - n, q + n, p - n, q + n, p + n], axis=1).reshape(-1, 3)


def body_mesh(arm_length: float, arm_colour,
              configuration=PLUS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vehicle's solid parts in its B-frame as one triangle soup with a colour per
    vertex, so that a browser draws them in one call: the arms along X_B and Y_B (turned by
    45 degrees for the 'X' configuration, frames.arm_turn), the
    hub, the four rotor discs in their spin colours and on them their spin arcs (strips,
    not line objects, whose shader a software renderer pays per segment). Vertices are
    not shared between triangles (flat normals). Returns (vertices (N, 3), faces (M, 3),
    colours (N, 3))."""
    l = arm_length  # noqa: E741
    parts = [
        (box_mesh((2 * l, 0.025, 0.015)), arm_colour),
        (box_mesh((0.025, 2 * l, 0.015)), arm_colour),
        (box_mesh((0.3 * l, 0.3 * l, 0.12 * l)), arm_colour),
    ]
    disc = disc_mesh(0.45 * l, 0.02 * l + 0.004, DISC_SEGMENTS)
    for rotor, centre in zip(ROTORS, rotor_positions_B(l), strict=True):
        vertices, faces = disc
        parts.append(((vertices + centre + (0.0, 0.0, 0.04 * l), faces),
                      SPIN_COLOURS[rotor.spin]))
    triangles, colours = [], []
    for (vertices, faces), colour in parts:
        triangles.append(np.asarray(vertices, dtype=float)[faces].reshape(-1, 3))
        colours.append(np.tile(np.asarray(colour, dtype=np.uint8), (3 * len(faces), 1)))
    # The spin arcs as flat strips just above the discs, a lighter shade of their colour.
    arcs, arc_colours = spin_arcs(l)
    top = 0.04 * l + (0.02 * l + 0.004) / 2 + 0.001
    arcs = np.asarray(arcs, dtype=float)
    arcs[..., 2] = top
    strips = strip_triangles(arcs, SPIN_STRIP_WIDTH)
    triangles.append(strips)
    tint = np.rint(0.45 * arc_colours[:, 0].astype(float) + 0.55 * 255).astype(np.uint8)
    colours.append(np.repeat(tint, 6, axis=0))
    vertices = turn_about_z(np.vstack(triangles), arm_turn(configuration)).astype(np.float32)
    faces = np.arange(len(vertices), dtype=np.uint32).reshape(-1, 3)
    return vertices, faces, np.vstack(colours)


def srgb_to_linear(rgb) -> np.ndarray:
    """sRGB colours 0..255 as linear 0..1, as glTF's vertex colours are (three.js turns
    viser's own mesh colours from sRGB the same way, so the parts keep their colours)."""
    c = np.asarray(rgb, dtype=float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def glb(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray, *,
        lit: bool = True) -> bytes:
    """A binary glTF 2.0 of one triangle mesh with a colour per vertex (sRGB 0..255) and a
    plain material (no metal, fully rough: what viser gives its own meshes), or, not
    `lit`, an unlit one (KHR_materials_unlit: the colours as they are, no lighting to
    compute per pixel)."""
    vertices = np.ascontiguousarray(vertices, dtype="<f4")
    indices = np.ascontiguousarray(np.asarray(faces).reshape(-1), dtype="<u4")
    linear = np.ascontiguousarray(srgb_to_linear(colours), dtype="<f4")
    views, chunks, offset = [], [], 0
    for array, target in ((indices, 34963), (vertices, 34962), (linear, 34962)):
        data = array.tobytes()
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data),
                      "target": target})
        chunks.append(data + b"\0" * (-len(data) % 4))
        offset += len(chunks[-1])
    document = {
        "asset": {"version": "2.0", "generator": "quadfmu viewer"},
        **({} if lit else {"extensionsUsed": ["KHR_materials_unlit"]}),
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1, "COLOR_0": 2},
                                    "indices": 0, "material": 0, "mode": 4}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1],
                                                "metallicFactor": 0.0,
                                                "roughnessFactor": 1.0},
                       **({} if lit else {"extensions": {"KHR_materials_unlit": {}}})}],
        "accessors": [
            {"bufferView": 0, "componentType": 5125, "count": int(indices.size),
             "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5126, "count": len(vertices), "type": "VEC3",
             "min": vertices.min(axis=0).tolist(), "max": vertices.max(axis=0).tolist()},
            {"bufferView": 2, "componentType": 5126, "count": len(linear), "type": "VEC3"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": offset}],
    }
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary = b"".join(chunks)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return (struct.pack("<4sII", b"glTF", 2, total)
            + struct.pack("<I4s", len(text), b"JSON") + text
            + struct.pack("<I4s", len(binary), b"BIN\0") + binary)


def body_glb(arm_length: float, arm_colour, configuration=PLUS) -> bytes:
    """`body_mesh` as a binary glTF with vertex colours (viser's meshes otherwise carry one
    colour each, and the parts would be seven meshes and seven draw calls)."""
    return glb(*body_mesh(arm_length, arm_colour, configuration))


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


def spin_arcs(arm_length: float) -> tuple[np.ndarray, np.ndarray]:
    """The four rotors' spin arcs in the B-frame as one set of segments (N, 2, 3) with
    their colours (N, 2, 3): one line object, one draw call."""
    l = arm_length  # noqa: E741
    points, colours = [], []
    for rotor, centre in zip(ROTORS, rotor_positions_B(l), strict=True):
        arc = spin_arc(0.75 * 0.45 * l, rotor.spin, 0.03 * l, segments=16)
        arc = arc + np.asarray(centre + (0.0, 0.0, 0.04 * l), dtype=np.float32)
        points.append(arc)
        colours.append(np.broadcast_to(np.asarray(SPIN_COLOURS[rotor.spin], np.uint8),
                                       arc.shape))
    return np.vstack(points).astype(np.float32), np.vstack(colours)


def decimate(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the points of a polyline to keep so that every point lies within
    `tolerance` of the polyline through the kept ones (Ramer-Douglas-Peucker); the first
    and last are always kept, and a point is dropped only if its distance to the chord
    between its kept neighbours is at most `tolerance`."""
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = points[i], points[j]
        inner = points[i + 1:j]
        chord = b - a
        length_sq = float(chord @ chord)
        if length_sq == 0.0:
            distance = np.linalg.norm(inner - a, axis=1)
        else:
            # distance to the segment a-b (not the infinite line: a trail may turn back)
            u = np.clip((inner - a) @ chord / length_sq, 0.0, 1.0)
            distance = np.linalg.norm(inner - (a + u[:, None] * chord), axis=1)
        k = int(np.argmax(distance))
        if distance[k] > tolerance:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return np.flatnonzero(keep)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(N-1, 2, 3) segments joining consecutive points; one degenerate segment for N < 2."""
    points = np.asarray(points, dtype=np.float32)
    if len(points) < 2:
        p = points[0] if len(points) else np.zeros(3, dtype=np.float32)
        return np.stack([p, p])[None]
    return np.stack([points[:-1], points[1:]], axis=1)


def trail_segments(points: np.ndarray, tolerance: float | None = None) -> np.ndarray:
    """The segments of a polyline, decimated to `tolerance` (m) when given, else thinned
    evenly to MAX_TRAIL_POINTS."""
    points = np.asarray(points, dtype=np.float32)
    if tolerance is not None:
        points = points[decimate(points, tolerance)]
    elif len(points) > MAX_TRAIL_POINTS:
        keep = np.unique(np.linspace(0, len(points) - 1, MAX_TRAIL_POINTS).astype(int))
        points = points[keep]
    return polyline_segments(points)


class GrowingTrail:
    """A trail that grows a few samples at a time (a live flight), decimated to
    `tolerance` without decimating it all again every frame: points that decimation has
    settled are kept, and only the stretch after the last of them is decimated anew."""

    def __init__(self, tolerance: float, limit: int = MAX_TRAIL_POINTS) -> None:
        self.tolerance = float(tolerance)
        self.limit = limit
        self.reset()

    def reset(self) -> None:
        self.head = np.empty((0, 3))  # settled vertices
        self.pending = np.empty((0, 3))  # samples from the last settled one on
        self.seen = 0

    def update(self, positions: np.ndarray, count: int) -> np.ndarray:
        """The trail's vertices, given the newest `positions` (oldest first) and `count`,
        the samples recorded since the flight (re)started."""
        if count < self.seen:
            self.reset()
        new = min(count - self.seen, len(positions))
        if new > 0:
            self.pending = np.vstack([self.pending, np.asarray(positions, float)[-new:]])
        self.seen = count
        kept = decimate(self.pending, self.tolerance)
        if len(kept) > 2:
            # Settle all but the last two kept points; the stretch from the second-last
            # on may still change as samples come.
            self.head = np.vstack([self.head, self.pending[kept[:-2]]])[-self.limit:]
            self.pending = self.pending[kept[-2]:]
            kept = decimate(self.pending, self.tolerance)
        return np.vstack([self.head, self.pending[kept]])


GRID_HALF_WIDTH = 20.0  # m: the ground grid spans ±20 m about the origin
GRID_CELL = 1.0  # m between lines; every fifth line (5 m) a section line
GRID_COLOURS = ((200, 200, 200), (150, 150, 150))  # cell and section lines
GRID_WIDTHS = (0.006, 0.01)  # m: cell and section lines
BACKGROUND = (255, 255, 255)  # viser's light theme, which the grid fades into


def ground_grid_mesh(half_width: float = GRID_HALF_WIDTH, cell: float = GRID_CELL,
                     pieces: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ground grid in the X_E-Y_E plane as one mesh of thin flat strips with vertex
    colours, (vertices, faces, colours): lines every `cell` along X_E and Y_E, each cut
    into `pieces` whose colour fades into the background towards the grid's edge, so that
    it ends softly as viser's own grid does. (viser's grid is a shader run on every pixel
    of the ground plane, and line objects a shader per segment: in a software renderer
    either cost more than the rest of the scene; strips of two triangles cost little.)"""
    ticks = np.arange(-half_width, half_width + 1e-9, cell)
    cuts = np.linspace(-half_width, half_width, pieces + 1)
    vertices, colours = [], []
    for a in ticks:
        section = int(round(a / cell)) % 5 == 0
        base = np.asarray(GRID_COLOURS[section], dtype=float)
        half = GRID_WIDTHS[section] / 2
        for u, v in zip(cuts[:-1], cuts[1:], strict=True):
            for axis in (0, 1):  # a line along X_E at Y_E = a, and one along Y_E at X_E = a
                ends = np.array([[u, a, 0.0], [v, a, 0.0]])
                side = np.array([0.0, half, 0.0])
                if axis:  # mirrored: the side turns over so the strip still faces +Z
                    ends, side = ends[:, [1, 0, 2]], -side[[1, 0, 2]]
                r = np.linalg.norm(ends[:, :2], axis=1) / half_width
                fade = np.clip((r - 0.3) / 0.7, 0.0, 1.0) ** 2
                ca, cb = base + (np.asarray(BACKGROUND) - base) * fade[:, None]
                p, q = ends
                vertices.extend([p - side, q - side, q + side, p - side, q + side, p + side])
                colours.extend([ca, cb, cb, ca, cb, ca])
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.arange(len(vertices), dtype=np.uint32).reshape(-1, 3)
    return vertices, faces, np.rint(colours).astype(np.uint8)


def pixel_size(distance: float, height_px: int = 800, fov: float = math.radians(50.0)) -> float:
    """The size (m) one pixel covers at `distance` (m) from a camera of vertical field of
    view `fov` in a view `height_px` pixels high."""
    return 2.0 * distance * math.tan(fov / 2.0) / height_px


# Kept points per chunk of a played trail's head (Trail.split).
TRAIL_CHUNK = 128


class Trail:
    """A run's trail up to each sample, decimated to `tolerance` without decimating the
    whole prefix every frame: the whole path is decimated once, and the trail to sample i
    is the kept points before i and the decimated stretch from the last of them to i."""

    def __init__(self, positions: np.ndarray, tolerance: float) -> None:
        self.positions = np.asarray(positions, dtype=float)
        self.tolerance = float(tolerance)
        self.kept = decimate(self.positions, self.tolerance)

    def points(self, i: int) -> np.ndarray:
        """The trail's vertices from the start to sample i."""
        head, tip = self.split(i)
        return np.vstack([head[:-1], tip])

    def split(self, i: int, chunk: int = TRAIL_CHUNK) -> tuple[np.ndarray, np.ndarray]:
        """The trail to sample i in two parts that meet at a vertex: the head, whole
        chunks of `chunk` kept points, which changes only every `chunk` kept points, and
        the tip from there to sample i, which changes every frame (so a frame re-sends
        fewer than `chunk` vertices however long the trail)."""
        i = int(np.clip(i, 0, len(self.positions) - 1))
        j = int(np.searchsorted(self.kept, i, side="right"))  # kept[:j] <= i
        start = int(self.kept[j - 1])
        tail = self.positions[start:i + 1]
        cut = (j - 1) // chunk * chunk  # kept[cut] ends the head, starts the tip
        head = self.positions[self.kept[:cut + 1]]
        tip = np.vstack([self.positions[self.kept[cut:j - 1]],
                         tail[decimate(tail, self.tolerance)]])
        return head, tip


def rotor_thrusts(rpm, b: float) -> np.ndarray:
    """f_i = b·ω_i², N, for rotor speeds n_i in rpm (the summands of eq. 16): the arrows'
    lengths. U1..U4 themselves are the FMU's outputs, never recomputed here."""
    omega = np.asarray(rpm, dtype=float) / RPM_PER_RAD_S
    return b * omega**2


def shown_rpm(sample: Mapping[str, float]) -> list[float] | None:
    """The rotor speeds a sample's arrows show (see ACTUAL_RPM), None where it has none."""
    for names in (ACTUAL_RPM, RPM):
        values = [sample.get(n) for n in names]
        if all(v is not None for v in values):
            return values
    return None


def _fmt(value: float | None, spec: str) -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, spec)


def _degrees(value: float | None) -> float | None:
    return None if value is None else math.degrees(value)


# The readout rows: label, the names shown together, their format, unit and conversion.
# A row shows where a run has any of its names; add a row for a new output.
READOUT_ROWS: tuple[tuple[str, tuple[str, ...], str, str, object], ...] = (
    ("time", ("time",), ".2f", "s", None),
    ("n1 · n2 · n3 · n4", RPM, ".1f", "rpm", None),
    ("U1", CONTROLS[:1], ".4f", "N", None),
    ("U2 · U3 · U4", CONTROLS[1:], ".3e", "N·m", None),
    ("X · Y · Z", ("X", "Y", "Z"), ".3f", "m", None),
    ("φ · θ · ψ", ("phi", "theta", "psi"), ".2f", "°", _degrees),
)

# Rows shown where a run flies on throttles (input_mode 2: motors and battery), whose
# battery outputs every run of the FMU carries but only these use.
MOTOR_READOUT_ROWS: tuple[tuple[str, tuple[str, ...], str, str, object], ...] = (
    ("throttle 1 · 2 · 3 · 4", THROTTLE, ".3f", "", None),
    ("n1 · n2 · n3 · n4 actual", ("n1_actual", "n2_actual", "n3_actual", "n4_actual"),
     ".1f", "rpm", None),
    ("i1 · i2 · i3 · i4", ("i1", "i2", "i3", "i4"), ".2f", "A", None),
    ("V_batt", ("V_batt",), ".2f", "V", None),
    ("I_batt", ("I_batt",), ".2f", "A", None),
    ("P_batt", ("P_batt",), ".1f", "W", None),
    ("SoC", ("SoC",), ".3f", "", None),
)


def _readout_cell(sample: Mapping[str, float], names, spec: str, unit: str, convert) -> str:
    values = [sample.get(n) for n in names]
    if convert is not None:
        values = [convert(v) for v in values]
    return f"{' · '.join(_fmt(v, spec) for v in values)} {unit}"


def readout_markdown(sample: Mapping[str, float] | None = None, *,
                     samples: list[Mapping[str, float]] | None = None,
                     labels: list[str] | None = None) -> str:
    """The readouts as a Markdown table: time, rotor speeds, U1..U4, position, attitude;
    one value column per run (`samples` with their `labels`), or one for `sample`."""
    if samples is None:
        samples = [sample or {}]
    header = "| | " + " | ".join(labels or [""] * len(samples)) + " |"
    rule = "|:--|" + "--:|" * len(samples)
    lines = [header, rule]
    throttled = any(THROTTLE[0] in x for x in samples)
    for label, names, spec, unit, convert in READOUT_ROWS + (MOTOR_READOUT_ROWS if throttled
                                                             else ()):
        if len(samples) > 1 and not any(n in x for x in samples for n in names):
            continue
        cells = [_readout_cell(x, names, spec, unit, convert) for x in samples]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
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
# For compared runs and sweep fans the trails carry the runs' colours (see Runs, Sweep).
LEGEND_RUNS = LEGEND.replace("**Magenta**: the trail.", "Trails in each run's colour.")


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


# Scene nodes per vehicle: B-frame, body (with the spin arcs), thrust arrows, four rotor labels,
# trail (and its tip) and path (and a name label when runs are compared).
NODES_PER_VEHICLE = 10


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
        labels: list[str] | None = None,
    ) -> None:
        self.server = server
        self.labels = list(labels or [""])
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
        self.follow = True
        self.camera_offset = np.array([-1.0, -1.8, 0.8]) * max(self.arm_length / 0.25, 0.4)
        # Trails and paths are decimated to half a pixel at the camera's default distance
        # from the vehicle in a view 800 px high (fov 50°): what the screen can show.
        self.trail_tolerance = 0.5 * pixel_size(float(np.linalg.norm(self.camera_offset)))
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
        path = scene.add_line_segments(
            f"/path{suffix}",
            polyline_segments(np.zeros((1, 3))),
            PATH_COLOUR if self.runs == 1 else _faded(colour),
            thickness=2.0,
            thickness_units="screen",
            visible=False,
        )
        trail = scene.add_line_segments(
            f"/trail{suffix}",
            polyline_segments(np.zeros((1, 3))),
            colour,
            thickness=4.0,
            thickness_units="screen",
        )
        tip = scene.add_line_segments(
            f"/trail{suffix}/tip",
            polyline_segments(np.zeros((1, 3))),
            colour,
            thickness=4.0,
            thickness_units="screen",
        )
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
        self.show_all([sample], [trail])

    def show_all(self, samples, trails) -> None:
        """Moves vehicle k to samples[k] with trail trails[k], all in one message to the
        browsers; the cameras follow the first. A trail is the index of the sample in the
        path given to `set_path` (its decimated trail to there), or the points so far (as
        given: see GrowingTrail; thinned to MAX_TRAIL_POINTS), or None (unchanged)."""
        with self._lock, self.server.atomic():
            for nodes, sample, trail in zip(self.vehicles, samples, trails, strict=False):
                self._place(nodes, sample, trail)
        self._track(np.array([samples[0][n] for n in ("X", "Y", "Z")], dtype=float))

    def _place(self, nodes: VehicleNodes, sample: Mapping[str, float], trail) -> None:
        position = np.array([sample["X"], sample["Y"], sample["Z"]], dtype=float)
        wxyz = np.array([sample["qw"], sample["qx"], sample["qy"], sample["qz"]], dtype=float)
        wxyz /= np.linalg.norm(wxyz)
        nodes.frame.position = position
        nodes.frame.wxyz = wxyz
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


class Readouts:
    """The GUI panel's readouts (time, four rpm, U1..U4, position, roll/pitch/yaw in °), one
    column per run."""

    def __init__(self, server: viser.ViserServer, labels: list[str] | None = None) -> None:
        self.labels = labels if labels and len(labels) > 1 else None
        with server.gui.add_folder("Readouts"):
            self.markdown = server.gui.add_markdown(readout_markdown({}))

    def show(self, sample: Mapping[str, float] | None = None, *, samples=None) -> None:
        self.markdown.content = readout_markdown(sample, samples=samples, labels=self.labels)
