"""The platforms a build is for: FMI 2.0's binaries folders (linux64, ...), FMI 3.0's platform
tuples (x86_64-linux, ...), zig's targets for each, and the wheel platforms (setup.py)."""

from __future__ import annotations

import platform
import sys

from quadfmu_build.errors import BuildError

# How --platforms builds each FMI 2.0 platform with zig: the targets (one each, two joined into a
# universal library for darwin64), and the library's suffix.
ZIG_TARGETS = {
    "linux64": ["x86_64-linux-gnu.2.17"],
    "win64": ["x86_64-windows-gnu"],
    "darwin64": ["x86_64-macos.11.0", "aarch64-macos.11.0"],
}
SUFFIXES = {"linux64": ".so", "win64": ".dll", "darwin64": ".dylib"}

# The platforms a wheel is built for (build_all, setup.py), by the wheel's platform tag: the
# FMI 2.0 binaries folder and zig's targets. manylinux2014 is glibc 2.17, which the Linux
# targets name. FMI 2.0 names no CPU: the aarch64 library sits in linux64 too, where fmpy looks
# on an aarch64 machine.
WHEEL_PLATFORMS = {
    "manylinux2014_x86_64": ("linux64", ZIG_TARGETS["linux64"]),
    "manylinux2014_aarch64": ("linux64", ["aarch64-linux-gnu.2.17"]),
    "win_amd64": ("win64", ZIG_TARGETS["win64"]),
    "macosx_11_0_universal2": ("darwin64", ZIG_TARGETS["darwin64"]),
}


def batch_library_name() -> str:
    """The batch library's file name on this machine: its platform's library suffix."""
    return "libquadbatch" + SUFFIXES[platform_dir()]


def cross_batch_library_name(zig_target: str) -> str:
    """The batch library's file name for a zig target: its OS's library suffix."""
    suffix = ".dylib" if "macos" in zig_target else ".dll" if "windows" in zig_target else ".so"
    return f"libquadbatch-{zig_target}{suffix}"


def platform_dir() -> str:
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "win"}.get(platform.system())
    if system is None:
        raise BuildError(f"unsupported build platform {platform.system()!r}")
    return system + bits


def parse_platforms(text: str) -> dict[str, str | tuple[str, ...]]:
    """--platforms: platform directory -> "host" (the system compiler) or the zig targets it
    is cross-compiled for (several are joined into one universal library).

    "host" is this machine's platform with its compiler, "all" every platform with zig, and
    a comma-separated list names platforms (linux64, win64, darwin64) to cross-compile, or
    wheel platforms (manylinux2014_aarch64, ...: WHEEL_PLATFORMS) for a CPU of their own."""
    chosen: dict[str, str | tuple[str, ...]] = {}
    for word in (w.strip() for w in text.split(",")):
        if word == "host":
            entries = [(platform_dir(), "host")]
        elif word == "all":
            entries = [(name, tuple(targets)) for name, targets in ZIG_TARGETS.items()]
        elif word in ZIG_TARGETS:
            entries = [(word, tuple(ZIG_TARGETS[word]))]
        elif word in WHEEL_PLATFORMS:
            name, targets = WHEEL_PLATFORMS[word]
            entries = [(name, tuple(targets))]
        else:
            raise BuildError(f"--platforms: unknown platform {word!r}; choose from host, all, "
                             + ", ".join([*ZIG_TARGETS, *WHEEL_PLATFORMS]))
        for name, how in entries:
            if name in chosen:
                raise BuildError(f"--platforms: {name} is named twice")
            chosen[name] = how
    return chosen


def host_platform_tuple() -> str:
    """FMI 3.0's name for this machine's binaries folder, e.g. x86_64-linux."""
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(platform.machine().lower(),
                                                          platform.machine().lower())
    system = {"Linux": "linux", "Darwin": "darwin", "Windows": "windows"}[platform.system()]
    return f"{machine}-{system}"


def library_suffix(folder: str) -> str:
    """The shared library suffix of a binaries folder, FMI 2.0's (linux64) or 3.0's
    (x86_64-linux)."""
    if folder in SUFFIXES:
        return SUFFIXES[folder]
    return {"linux": ".so", "windows": ".dll", "darwin": ".dylib"}[folder.rsplit("-", 1)[1]]


def fmi3_platform_tuple(zig_target: str) -> str:
    """FMI 3.0's binaries folder of a zig target: x86_64-linux-gnu.2.17 -> x86_64-linux,
    aarch64-macos.11.0 -> aarch64-darwin."""
    arch, system = zig_target.split("-")[:2]
    return f"{arch}-{ {'macos': 'darwin'}.get(system.split('.')[0], system.split('.')[0]) }"


def binary_folders(chosen: dict[str, str | tuple[str, ...]],
              fmi_version: str) -> list[tuple[str, str | tuple[str, ...]]]:
    """(binaries folder, "host" or zig targets) for each chosen platform: FMI 2.0's folders
    (darwin64 one universal library of two slices) or FMI 3.0's platform tuples, one
    architecture each."""
    out: list[tuple[str, str | tuple[str, ...]]] = []
    for name, how in chosen.items():
        if fmi_version == "2.0":
            out.append((name, how))
        elif how == "host":
            out.append((host_platform_tuple(), how))
        else:
            out += [(fmi3_platform_tuple(target), (target,)) for target in how]
    return out


def host_wheel_platform() -> str:
    """The wheel platform (WHEEL_PLATFORMS) zig builds for this machine."""
    machine = platform.machine().lower()
    if sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc":
        tag = {"x86_64": "manylinux2014_x86_64", "amd64": "manylinux2014_x86_64",
               "aarch64": "manylinux2014_aarch64", "arm64": "manylinux2014_aarch64"}.get(machine)
    elif sys.platform == "win32":
        tag = "win_amd64" if machine in ("amd64", "x86_64") else None
    elif sys.platform == "darwin":
        tag = "macosx_11_0_universal2" if machine in ("x86_64", "arm64") else None
    else:
        tag = None
    if tag is None:
        raise BuildError(f"no zig build for this machine ({sys.platform}, {machine}, "
                         f"{' '.join(platform.libc_ver()) or 'no glibc'}): build with its own "
                         "C compiler instead (pip: -C--build-option=--cc=cc)")
    return tag
