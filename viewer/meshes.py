"""The scene's solid parts as triangle meshes with a colour per vertex, in the frame they are
drawn in: the vehicle's body in its B-frame (arms, hub, rotor discs in their spin colours
and the spin arcs on them) and the ground grid in the E-frame. Each becomes one glTF
(gltf.py) and so one draw call in the browser."""

from __future__ import annotations

import math

import numpy as np

from .frames import PLUS, ROTORS, SPIN_COLOURS, arm_turn, rotor_positions_B, turn_about_z
from .gltf import glb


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


def body_glb(arm_length: float, arm_colour, configuration=PLUS, *,
             opacity: float = 1.0) -> bytes:
    """`body_mesh` as a binary glTF with vertex colours (viser's meshes otherwise carry one
    colour each, and the parts would be seven meshes and seven draw calls); below an
    `opacity` of 1 translucent (the estimated vehicle's ghost)."""
    return glb(*body_mesh(arm_length, arm_colour, configuration), opacity=opacity)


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
