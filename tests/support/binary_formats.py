"""Just enough of ELF, PE/COFF and Mach-O to check an FMU's binaries from Python.

No toolchain is needed to read what a binary exports and what it needs: the formats are
parsed here from their published layouts (the System V ABI for ELF, Microsoft's PE format,
Apple's <mach-o/loader.h> and <mach-o/fat.h>). Only 64-bit little-endian images.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field


def kind(data: bytes) -> str:
    """"elf", "pe", "macho", "macho-universal" or "unknown"."""
    if data[:4] == b"\x7fELF":
        return "elf"
    if data[:2] == b"MZ":
        return "pe"
    if data[:4] == b"\xcf\xfa\xed\xfe":
        return "macho"
    if data[:4] == b"\xca\xfe\xba\xbe":
        return "macho-universal"
    return "unknown"


def _cstring(data: bytes, offset: int) -> str:
    return data[offset:data.index(b"\0", offset)].decode()


# ---- ELF -----------------------------------------------------------------------------------


@dataclass
class Elf:
    machine: int          # 62 = x86-64
    type: int             # 3 = ET_DYN, a shared object
    exports: set[str]     # defined global functions of default visibility
    needed: list[str]     # DT_NEEDED libraries
    versions: set[str]    # symbol versions required of them, e.g. GLIBC_2.2.5


def read_elf(data: bytes) -> Elf:
    if data[4] != 2 or data[5] != 1:
        raise ValueError("not a 64-bit little-endian ELF file")
    e_type, e_machine = struct.unpack_from("<HH", data, 16)
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize)
                for i in range(shnum)]
    exports: set[str] = set()
    needed: list[str] = []
    versions: set[str] = set()
    for _name, sh_type, _flags, _addr, offset, size, link, _info, _align, entsize in sections:
        strtab = sections[link][4] if link < len(sections) else 0
        if sh_type == 11:  # SHT_DYNSYM
            for i in range(size // entsize):
                st_name, st_info, st_other, st_shndx, _v, _s = struct.unpack_from(
                    "<IBBHQQ", data, offset + i * entsize)
                bind, typ, visibility = st_info >> 4, st_info & 0xF, st_other & 3
                if bind in (1, 2) and typ == 2 and st_shndx != 0 and visibility == 0:
                    exports.add(_cstring(data, strtab + st_name))
        elif sh_type == 6:  # SHT_DYNAMIC
            for i in range(size // 16):
                tag, value = struct.unpack_from("<qQ", data, offset + 16 * i)
                if tag == 1:  # DT_NEEDED
                    needed.append(_cstring(data, strtab + value))
        elif sh_type == 0x6FFFFFFE:  # SHT_GNU_verneed
            entry = offset
            while True:
                _ver, count, _file, aux, nxt = struct.unpack_from("<HHIII", data, entry)
                at = entry + aux
                for _ in range(count):
                    _hash, _fl, _other, name, next_aux = struct.unpack_from("<IHHII", data, at)
                    versions.add(_cstring(data, strtab + name))
                    at += next_aux
                if nxt == 0:
                    break
                entry += nxt
    return Elf(e_machine, e_type, exports, needed, versions)


def glibc_version(versions: set[str]) -> tuple[int, ...]:
    """The newest GLIBC_x.y a binary asks for."""
    found = [tuple(int(p) for p in v[6:].split(".")) for v in versions if v.startswith("GLIBC_")
             and v[6:].replace(".", "").isdigit()]
    return max(found, default=(0,))


# ---- PE/COFF ------------------------------------------------------------------------------


@dataclass
class Pe:
    machine: int          # 0x8664 = x86-64
    is_dll: bool
    exports: set[str]
    imports: list[str]    # DLL names


def read_pe(data: bytes) -> Pe:
    pe, = struct.unpack_from("<I", data, 0x3C)
    if data[pe:pe + 4] != b"PE\0\0":
        raise ValueError("no PE signature")
    machine, nsections, _ts, _sym, _nsym, opt_size, characteristics = struct.unpack_from(
        "<HHIIIHH", data, pe + 4)
    opt = pe + 24
    magic, = struct.unpack_from("<H", data, opt)
    if magic != 0x20B:
        raise ValueError("not a PE32+ (64-bit) image")
    ndirs, = struct.unpack_from("<I", data, opt + 108)
    dirs = [struct.unpack_from("<II", data, opt + 112 + 8 * i) for i in range(ndirs)]
    sections = [struct.unpack_from("<8sIIII", data, opt + opt_size + 40 * i)
                for i in range(nsections)]

    def offset(rva: int) -> int:
        for _name, vsize, vaddr, raw_size, raw_ptr in sections:
            if vaddr <= rva < vaddr + max(vsize, raw_size):
                return raw_ptr + rva - vaddr
        raise ValueError(f"RVA {rva:#x} is in no section")

    exports: set[str] = set()
    export_rva, export_size = dirs[0]
    if export_size:
        at = offset(export_rva)
        n_names, = struct.unpack_from("<I", data, at + 24)
        names_rva, = struct.unpack_from("<I", data, at + 32)
        for i in range(n_names):
            name_rva, = struct.unpack_from("<I", data, offset(names_rva) + 4 * i)
            exports.add(_cstring(data, offset(name_rva)))
    imports: list[str] = []
    import_rva, import_size = dirs[1]
    if import_size:
        at = offset(import_rva)
        while True:
            lookup, _ts, _chain, name_rva, thunk = struct.unpack_from("<IIIII", data, at)
            if not (lookup or name_rva or thunk):
                break
            imports.append(_cstring(data, offset(name_rva)))
            at += 20
    return Pe(machine, bool(characteristics & 0x2000), exports, imports)


# ---- Mach-O -------------------------------------------------------------------------------

CPU_X86_64, CPU_ARM64 = 0x01000007, 0x0100000C


@dataclass
class MachO:
    cputype: int
    filetype: int                 # 6 = MH_DYLIB
    install_name: str | None      # LC_ID_DYLIB
    min_os: tuple[int, int, int] | None
    signed: bool                  # has LC_CODE_SIGNATURE (arm64 must, to load at all)
    exports: set[str] = field(default_factory=set)   # C names, without the leading "_"
    libraries: list[str] = field(default_factory=list)


def read_universal(data: bytes) -> list[tuple[int, int, int, int]]:
    """The slices of a universal file: (cputype, offset, size, align)."""
    magic, count = struct.unpack_from(">II", data)
    if magic != 0xCAFEBABE:
        raise ValueError("not a universal Mach-O file")
    out = []
    for i in range(count):
        cputype, _sub, offset, size, align = struct.unpack_from(">iiIII", data, 8 + 20 * i)
        out.append((cputype, offset, size, align))
    return out


def _uleb(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, at


def _trie_names(data: bytes, start: int, size: int) -> set[str]:
    """The symbol names of a dyld export trie."""
    names: set[str] = set()
    stack = [(0, "")]
    while stack:
        node, prefix = stack.pop()
        at = start + node
        terminal, at = _uleb(data, at)
        if terminal:
            names.add(prefix)
        at += terminal
        children = data[at]
        at += 1
        for _ in range(children):
            end = data.index(b"\0", at)
            edge = data[at:end].decode()
            child, at = _uleb(data, end + 1)
            stack.append((child, prefix + edge))
    return names


def read_macho(data: bytes) -> MachO:
    magic, cputype, _sub, filetype, ncmds, _size, _flags = struct.unpack_from("<IiiIIII", data)
    if magic != 0xFEEDFACF:
        raise ValueError("not a 64-bit Mach-O file")
    out = MachO(cputype, filetype, None, None, False)
    at = 32
    for _ in range(ncmds):
        cmd, cmdsize = struct.unpack_from("<II", data, at)
        if cmd == 0xD:  # LC_ID_DYLIB
            name_off, = struct.unpack_from("<I", data, at + 8)
            out.install_name = _cstring(data, at + name_off)
        elif cmd in (0xC, 0x18):  # LC_LOAD_DYLIB, LC_LOAD_WEAK_DYLIB
            name_off, = struct.unpack_from("<I", data, at + 8)
            out.libraries.append(_cstring(data, at + name_off))
        elif cmd == 0x32:  # LC_BUILD_VERSION
            minos, = struct.unpack_from("<I", data, at + 12)
            out.min_os = (minos >> 16, (minos >> 8) & 0xFF, minos & 0xFF)
        elif cmd == 0x24:  # LC_VERSION_MIN_MACOSX
            version, = struct.unpack_from("<I", data, at + 8)
            out.min_os = (version >> 16, (version >> 8) & 0xFF, version & 0xFF)
        elif cmd == 0x1D:  # LC_CODE_SIGNATURE
            out.signed = True
        elif cmd == 0x80000022:  # LC_DYLD_INFO_ONLY
            export_off, export_size = struct.unpack_from("<II", data, at + 40)
            if export_size:
                out.exports |= _trie_names(data, export_off, export_size)
        elif cmd == 0x80000033:  # LC_DYLD_EXPORTS_TRIE
            off, size = struct.unpack_from("<II", data, at + 8)
            if size:
                out.exports |= _trie_names(data, off, size)
        at += cmdsize
    out.exports = {name[1:] for name in out.exports if name.startswith("_")}
    return out
