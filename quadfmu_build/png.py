"""terminalsAndIcons/icon.png, drawn and encoded here (zlib; no imaging library)."""

from __future__ import annotations

import struct
import zlib


def render_icon_png(size: int = 128) -> bytes:
    """terminalsAndIcons/icon.png: the '+' quadcopter seen from above (rotor 1 at the top,
    along X_B), drawn here pixel by pixel and written as a PNG with zlib: arms along the axes,
    a rotor disc at each end, the body in the middle; transparent elsewhere."""
    c = (size - 1) / 2.0
    arm, rotor, body, half_width = 0.34 * size, 0.14 * size, 0.11 * size, 0.035 * size
    colours = {"arm": (60, 60, 70, 255), "body": (200, 60, 40, 255),
               "rotor": (70, 130, 200, 200), "front": (230, 160, 40, 220)}
    rows = []
    for j in range(size):
        row = bytearray([0])  # filter type 0 for each scanline
        for i in range(size):
            x, y = i - c, c - j  # y up: rotor 1 (front) at the top
            pixel = (0, 0, 0, 0)
            on_arm = (abs(x) <= half_width and abs(y) <= arm) or (
                abs(y) <= half_width and abs(x) <= arm)
            if on_arm:
                pixel = colours["arm"]
            for k, (rx, ry) in enumerate(((0, arm), (arm, 0), (0, -arm), (-arm, 0))):
                if (x - rx) ** 2 + (y - ry) ** 2 <= rotor**2 and not on_arm:
                    pixel = colours["front"] if k == 0 else colours["rotor"]
            if x * x + y * y <= body**2:
                pixel = colours["body"]
            row += bytes(pixel)
        rows.append(bytes(row))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", size, size, 8, 6, 0, 0, 0)  # 8-bit RGBA
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
            + chunk(b"IDAT", zlib.compress(b"".join(rows), 9)) + chunk(b"IEND", b""))
