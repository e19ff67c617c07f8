"""A universal ("fat") Mach-O library from thin ones, as lipo writes it."""

from __future__ import annotations

import struct
from pathlib import Path

from quadfmu_build.errors import BuildError


def write_universal_macho(slices: list[Path], out: Path) -> None:
    """Joins thin Mach-O libraries into one universal ("fat") file, as lipo does: a big-endian
    header listing each slice's CPU type, offset and size, the slices page-aligned after it."""
    parts = [path.read_bytes() for path in slices]
    align = 14  # 2**14 = 16 KiB, the arm64 page size, for every slice
    entries, offset = [], 8 + 20 * len(parts)
    for data in parts:
        magic, cputype, cpusubtype = struct.unpack_from("<Iii", data)
        if magic != 0xFEEDFACF:
            raise BuildError(f"not a 64-bit Mach-O file: {magic:#x}")
        start = -(-offset // (1 << align)) * (1 << align)
        entries.append((cputype, cpusubtype, start, len(data), align))
        offset = start + len(data)
    out_bytes = bytearray(struct.pack(">II", 0xCAFEBABE, len(parts)))
    for entry in entries:
        out_bytes += struct.pack(">iiIII", *entry)
    for (_, _, start, _, _), data in zip(entries, parts, strict=True):
        out_bytes += b"\0" * (start - len(out_bytes))
        out_bytes += data
    out.write_bytes(bytes(out_bytes))
