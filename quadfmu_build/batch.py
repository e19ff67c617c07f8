"""The batch library (quadfmu.batch): the same core without FMI, for many flights at once,
with the lane loops compiled once per instruction set and the gym env beside them."""

from __future__ import annotations

import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

from quadfmu_build.build_cache import cached_build
from quadfmu_build.compilers import (
    CFLAGS,
    GCC_LANE_CFLAGS,
    LANE_CFLAGS,
    find_compiler,
    zig_cc,
    zig_environment,
)
from quadfmu_build.errors import BuildError
from quadfmu_build.files import atomic_write
from quadfmu_build.headers import write_core_headers
from quadfmu_build.macho import write_universal_macho
from quadfmu_build.paths import BATCH, CORE, DIST
from quadfmu_build.platforms import batch_library_name
from quadfmu_build.tables import find_source, load_spec

# The native batch path (quadfmu.batch): the same core without FMI, for many flights at once.
# The runner and its scalar steppers, and the SITL bridge's frame (quad_sitl.c: a servo packet
# in, the loaded FMU stepped, the reply out, for quadfmu.sitl; it calls no batch code).
BATCH_SOURCES = ["quad_batch.c", "quad_scalar.c", "quad_sitl.c"]
GYM_SOURCE = "quad_gym.c"  # the gym env over the batch core, in the same library
BATCH_HEADERS = ["quad_model.h", "quad_types.h", "quad_physics.h",
                 "quad_physics_base.h", "quad_physics_motors.h", "quad_math.h", "quad_lanes.h",
                 "quad_lane_block.h", "quad_lanes_euler_x86.h",
                 "quad_scalar.h", "quad_gym_env.h"]
# The lane loops (quad_lanes.c), compiled once per instruction set; quad_batch.c's dispatcher
# picks the widest the CPU runs. For x86-64: any x86-64 (SSE2), x86-64-v3 (AVX2), x86-64-v4
# (AVX-512), as GCC spells the levels and as zig does; other targets get the baseline alone.
LANE_SOURCE = "quad_lanes.c"
GYM_LANE_SOURCE = "quad_gym_lanes.c"  # the gym env's step, over the lanes, the same way
EULER_LANE_SOURCE = "quad_lanes_euler.c"  # the Euler angles of a block, the same way
LANE_ISAS_X86 = {"baseline": ("x86-64", "x86_64"), "avx2": ("x86-64-v3", "x86_64_v3"),
                 "avx512": ("x86-64-v4", "x86_64_v4")}


def batch_source(name: str) -> Path:
    """A source of the batch library: in batch/, or the core's."""
    return find_source(name, [BATCH, CORE])


def compiler_is_gcc(cc: list[str]) -> bool:
    out = subprocess.run([*cc, "--version"], capture_output=True, text=True)
    return "clang" not in out.stdout.lower() and "Free Software Foundation" in out.stdout


def lane_builds(x86: bool, gcc: bool, zig: bool) -> dict[str, list[str]]:
    """Instruction set -> the extra flags of its lane object."""
    extra = LANE_CFLAGS + (GCC_LANE_CFLAGS if gcc else [])
    if not x86:
        return {"baseline": extra}
    return {isa: [*extra, f"-march={names[1] if zig else names[0]}"]
            for isa, names in LANE_ISAS_X86.items()}


def build_batch_library(output: Path | str | None = None, *, cc: str | None = None,
                        extra_cflags: list[str] | None = None, quiet: bool = True,
                        zig_target: str | None = None) -> Path:
    """Builds the batch library (quad_batch.c and the lane loops, no FMI) and returns its path
    (default: dist/ and batch_library_name()). The physics is the FMU's source and the flags
    keep every operation (no contraction, no fast math), so both compute bit for bit the same.
    zig_target: cross-compile with zig (e.g. aarch64-macos.11.0) instead of the host compiler."""
    output = Path(output) if output is not None else DIST / batch_library_name()
    if zig_target is None:
        compiler = [find_compiler(cc)]
        x86 = platform.machine().lower() in ("x86_64", "amd64")
        target_flags: list[str] = []
        env = None
    else:
        compiler = zig_cc()
        x86 = zig_target.startswith("x86_64")
        target_flags = ["-target", zig_target, "-s"]
        if "macos" in zig_target:
            target_flags += [f"-Wl,-install_name,@rpath/{output.name}"]
        env = zig_environment()
    gcc = zig_target is None and compiler_is_gcc(compiler)
    extra = extra_cflags or []
    output.parent.mkdir(parents=True, exist_ok=True)
    spec = load_spec()
    with tempfile.TemporaryDirectory(prefix="quadfmu-batch-") as tmp:
        for name in [*BATCH_SOURCES, GYM_SOURCE, LANE_SOURCE, GYM_LANE_SOURCE,
                     EULER_LANE_SOURCE, *BATCH_HEADERS]:
            shutil.copyfile(batch_source(name), Path(tmp) / name)
        write_core_headers(Path(tmp), spec)

        def run(cmd: list[str]) -> None:
            result = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, env=env)
            if result.returncode != 0:
                raise BuildError("compilation failed:\n" + " ".join(cmd) + "\n" + result.stderr)

        common = [*compiler, *target_flags, *CFLAGS, *extra, "-I", ".",
                  f"-ffile-prefix-map={tmp}=."]
        commands, objects = [], []
        for isa, flags in lane_builds(x86, gcc, zig_target is not None).items():
            for source, stem in [(LANE_SOURCE, "lanes"), (GYM_LANE_SOURCE, "gym_lanes"),
                                 (EULER_LANE_SOURCE, "euler_lanes")]:
                objects.append(f"{stem}_{isa}.o")
                commands.append([*common, *flags, f"-DQUAD_LANES_ISA={isa}", "-c", source,
                                 "-o", objects[-1]])
        staged = Path(tmp) / output.name
        # Not the batch runner at -O3, whose scalar path (the benchmarks' yardstick) -O3 makes
        # slower.
        commands.append([*common, *BATCH_SOURCES, GYM_SOURCE, *objects, "-o", str(staged),
                         "-lm"])
        cached_build(commands, Path(tmp), staged, run)
        atomic_write(output, lambda tmp: shutil.copyfile(staged, tmp), executable=True)
    if not quiet:
        print(f"wrote {output}")
    return output


def batch_library_for(how: str | tuple[str, ...], out: Path, *, cc: str | None,
                       extra_cflags: list[str]) -> Path:
    """The batch library with the host compiler, or with zig for its targets (several
    joined into one universal Mach-O library)."""
    if how == "host":
        return build_batch_library(out, cc=cc, extra_cflags=extra_cflags)
    if len(how) == 1:
        return build_batch_library(out, extra_cflags=extra_cflags, zig_target=how[0])
    with tempfile.TemporaryDirectory(prefix="quadfmu-slices-") as slice_dir:
        slices = [build_batch_library(Path(slice_dir) / target / out.name,
                                      extra_cflags=extra_cflags, zig_target=target)
                  for target in how]
        joined = Path(slice_dir) / out.name
        write_universal_macho(slices, joined)
        return atomic_write(out, lambda tmp: shutil.copyfile(joined, tmp), executable=True)
