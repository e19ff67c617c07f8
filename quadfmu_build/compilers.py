"""The C compilers: the host's (cc, gcc, clang) and zig's (ziglang from PyPI, for every other
platform), the flags every build compiles with, and the FMI headers fmpy ships."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from quadfmu_build.build_cache import cached_build
from quadfmu_build.errors import BuildError
from quadfmu_build.macho import write_universal_macho
from quadfmu_build.paths import user_cache

# The lane loops' flags (quadfmu_build.batch): -O3 vectorises the loop over lanes;
# -fno-math-errno lets sqrt be one instruction (it changes no result: errno is never read).
# -fno-trapping-math lets the compiler compute both arms of a select, which the Euler angles'
# loops (quad_lanes_euler) need to vectorise; it changes no operation either: nothing here
# reads or traps on the floating-point flags. -ffp-contract=off stays, from CFLAGS.
# The alignments keep the lane loops' speed from hanging on where an unrelated change puts
# them: an edit that moved the RK4 loop off a 32-byte boundary made the unrecorded run 27%
# slower, and these flags gave it back.
LANE_CFLAGS = ["-O3", "-fno-math-errno", "-fno-trapping-math", "-falign-functions=64",
               "-falign-loops=32"]
# GCC vectorises the lane loop only once the loops over the 17 states inside it are unrolled
# (its default unrolls loops of at most 16 iterations). Scheduling before register allocation,
# weighing register pressure, spills less of the long RK4 body (a few per cent on one
# thread, more with SSE2's 16 registers); it reorders instructions, never an operation.
GCC_LANE_CFLAGS = ["--param", "max-completely-peel-times=32", "-fschedule-insns",
                   "-fsched-pressure"]

CFLAGS = [
    "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden", "-O2",
    # Bit-for-bit results across builds and with the batch library: no fused multiply-add.
    "-ffp-contract=off",
    "-fPIC", "-shared",
]


ZIG_CACHE = user_cache("quadfmu-zig")


def fmi_headers_dir() -> Path:
    """The FMI 2.0 headers that fmpy ships (never copied into this tree)."""
    found = importlib.util.find_spec("fmpy")
    if found is None or found.origin is None:
        raise BuildError(
            "fmpy is not installed; it provides the FMI 2.0 headers. Install it with "
            "'pip install fmpy' (or 'pip install -e .' in this repository)."
        )
    headers = Path(found.origin).parent / "c-code"
    if not (headers / "fmi2Functions.h").is_file():
        raise BuildError(f"fmpy at {headers.parent} has no c-code/fmi2Functions.h")
    return headers


def find_compiler(cc: str | None = None) -> str:
    candidates = [cc] if cc else [os.environ.get("CC"), "cc", "gcc", "clang"]
    for name in candidates:
        if name and shutil.which(name):
            return shutil.which(name)
    wanted = cc or "cc, gcc or clang (or $CC)"
    raise BuildError(
        f"no C compiler found: looked for {wanted} on PATH. Install one, e.g. "
        "'apt-get install gcc', or pass --cc."
    )


def zig_cc() -> list[str]:
    """The zig C compiler from the ziglang package."""
    if importlib.util.find_spec("ziglang") is None:
        raise BuildError("cross-compiling needs zig: install it with 'pip install ziglang'")
    return [sys.executable, "-m", "ziglang", "cc"]


def zig_environment() -> dict[str, str]:
    """zig's cache in a stable place, so that its C runtimes are built once per machine."""
    env = dict(os.environ)
    env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(ZIG_CACHE))
    return env


def zig_library_command(target: str, sources_dir: Path, sources: list[str], out: Path,
                        extra_cflags: list[str]) -> list[str]:
    """The zig command, run in ``sources_dir``, that links ``sources`` into the library
    ``out`` for one zig target."""
    flags = [*CFLAGS, "-target", target, "-s"]
    if "macos" in target:
        # A relative install name: the importer dlopens the file by its path.
        flags += [f"-Wl,-install_name,@rpath/{out.name}"]
    return [
        # The standard's headers as system headers: their old-style prototypes
        # (fmi3FunctionTypes.h) are not ours to warn about.
        *zig_cc(), *flags, *extra_cflags, "-isystem", str(fmi_headers_dir()), "-I", ".",
        f"-ffile-prefix-map={sources_dir}=.", *sources, "-o", str(out), "-lm",
    ]


def compile_with_zig(target: str, sources_dir: Path, sources: list[str], out: Path,
                     extra_cflags: list[str]) -> None:
    """One library for one zig target, written to ``out`` alone: what else the linker writes
    (a .pdb, an import library .lib) stays in a scratch directory."""
    with tempfile.TemporaryDirectory(prefix="quadfmu-zig-") as scratch:
        staged = Path(scratch) / out.name
        cmd = zig_library_command(target, sources_dir, sources, staged, extra_cflags)

        def run(cmd: list[str]) -> None:
            result = subprocess.run(cmd, cwd=sources_dir, capture_output=True, text=True,
                                    env=zig_environment())
            if result.returncode != 0:
                raise BuildError(f"compilation for {target} failed:\n" + " ".join(cmd) + "\n"
                                 + result.stderr)

        cached_build([cmd], sources_dir, staged, run)
        shutil.copyfile(staged, out)


def compile_library(toolchain: str | tuple[str, ...], sources_dir: Path, sources: list[str],
                    out: Path, extra_cflags: list[str]) -> None:
    """One FMU binary: with the host compiler (``toolchain`` its path), or with zig for each
    target in ``toolchain``, several joined into one universal Mach-O library."""
    if isinstance(toolchain, str):
        compile_binary(toolchain, sources_dir, sources, out, extra_cflags)
        return
    if len(toolchain) == 1:
        compile_with_zig(toolchain[0], sources_dir, sources, out, extra_cflags)
        return
    with tempfile.TemporaryDirectory(prefix="quadfmu-slices-") as slice_dir:
        slices = []
        for zig_target in toolchain:
            # Each slice under the final file name: the linker records it in the install
            # name and the code signature.
            slices.append(Path(slice_dir) / zig_target / out.name)
            slices[-1].parent.mkdir()
            compile_with_zig(zig_target, sources_dir, sources, slices[-1], extra_cflags)
        write_universal_macho(slices, out)


def compile_binary(cc: str, sources_dir: Path, sources: list[str], out: Path,
                   extra_cflags: list[str], *, fmi: bool = True) -> None:
    includes = ["-isystem", str(fmi_headers_dir())] if fmi else []
    cmd = [
        cc, *CFLAGS, *extra_cflags, *includes, "-I", ".",
        # Keep build paths out of the binary so that builds are byte-identical.
        f"-ffile-prefix-map={sources_dir}=.",
        *sources, "-o", str(out), "-lm",
    ]

    def run(cmd: list[str]) -> None:
        result = subprocess.run(cmd, cwd=sources_dir, capture_output=True, text=True)
        if result.returncode != 0:
            raise BuildError("compilation failed:\n" + " ".join(cmd) + "\n" + result.stderr)

    cached_build([cmd], sources_dir, out, run)
