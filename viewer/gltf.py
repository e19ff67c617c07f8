"""A binary glTF 2.0 (.glb) of one triangle mesh with a colour per vertex: how the scene
sends a part of many pieces as one node and one draw call (viser's own meshes carry one
colour each)."""

from __future__ import annotations

import json
import struct

import numpy as np


def srgb_to_linear(rgb) -> np.ndarray:
    """sRGB colours 0..255 as linear 0..1, as glTF's vertex colours are (three.js turns
    viser's own mesh colours from sRGB the same way, so the parts keep their colours)."""
    c = np.asarray(rgb, dtype=float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def glb(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray, *,
        lit: bool = True, opacity: float = 1.0) -> bytes:
    """A binary glTF 2.0 of one triangle mesh with a colour per vertex (sRGB 0..255) and a
    plain material (no metal, fully rough: what viser gives its own meshes), or, not
    `lit`, an unlit one (KHR_materials_unlit: the colours as they are, no lighting to
    compute per pixel). Below an `opacity` of 1 the material is blended (alphaMode BLEND:
    three.js draws it translucent) and seen from both sides."""
    if not 0.0 < opacity <= 1.0:
        raise ValueError(f"opacity must lie in (0, 1], got {opacity}")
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
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, float(opacity)],
                                                "metallicFactor": 0.0,
                                                "roughnessFactor": 1.0},
                       **({} if opacity == 1.0 else {"alphaMode": "BLEND",
                                                      "doubleSided": True}),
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
