"""The lane core's floating-point operations per vehicle-step, counted in the compiled code,
and the share of the machine's peak they reach (a row of benchmarks/run.py)."""

from __future__ import annotations

import functools
import os
from pathlib import Path

# The packed floating-point arithmetic of a lane loop: one operation per lane each.
_PACKED_FLOP = ("addpd", "subpd", "mulpd", "divpd", "sqrtpd", "minpd", "maxpd")


_WIDTH = {"baseline": 2, "avx2": 4, "avx512": 8}  # doubles per vector


def stage_lane_sources(folder: Path, sources: list[str]) -> list[str]:
    """Copies `sources` of the batch library and its headers into folder, writes the core's
    generated headers there, and returns the flags the library compiles its lane loops with
    (for an object or a program: without -shared)."""
    import shutil

    import quadfmu_build

    for name in [*sources, *quadfmu_build.BATCH_HEADERS]:
        shutil.copyfile(quadfmu_build.batch_source(name), folder / name)
    quadfmu_build.write_core_headers(folder, quadfmu_build.load_spec())
    return [f for f in (*quadfmu_build.CFLAGS, *quadfmu_build.LANE_CFLAGS,
                        *quadfmu_build.GCC_LANE_CFLAGS) if f != "-shared"]


@functools.cache
def _disassembly(isa: str) -> str:
    """objdump's listing of count.c (below), which includes quad_lanes.c, compiled as the
    batch library compiles it for `isa`: one compile for both counts (kept, as the build's
    libraries are, where QUADFMU_BUILD_CACHE names a folder)."""
    import subprocess
    import tempfile

    import quadfmu_build
    from quadfmu_build.build_cache import cached_build

    march = {"baseline": "x86-64", "avx2": "x86-64-v3", "avx512": "x86-64-v4"}[isa]
    with tempfile.TemporaryDirectory() as tmp:
        flags = stage_lane_sources(Path(tmp), [quadfmu_build.LANE_SOURCE,
                                               quadfmu_build.EULER_LANE_SOURCE])
        (Path(tmp) / "count.c").write_text(
            '#include "quad_lanes.c"\n#include "quad_lanes_euler.c"\n'
            "void count_rk4(const QuadLaneInputs *restrict in, double (*restrict x)[QUAD_LANES])"
            "\n{ lanes_rk4(in, QUAD_BODY_FRAME, KIND_paper, 1e-3, x); }\n")
        compile_count = ["gcc", *flags, f"-march={march}", f"-DQUAD_LANES_ISA={isa}", "-I", tmp,
                         "-c", "count.c", "-o", "count.o"]
        cached_build([compile_count], Path(tmp), Path(tmp) / "count.o",
                     lambda cmd: subprocess.run(cmd, cwd=tmp, check=True))
        return subprocess.run(["objdump", "-d", "--no-show-raw-insn", "count.o"], cwd=tmp,
                              check=True, capture_output=True, text=True).stdout


def _disassembled(isa: str, function: str) -> list[tuple[int, str]]:
    """(address, instruction) of `function` in _disassembly(isa)."""
    import re

    text = _disassembly(isa)
    body = text[text.index(f"<{function}>:"):].split("\n\n")[0].splitlines()
    return [(int(m[1], 16), m[2]) for line in body
            if (m := re.match(r"\s*([0-9a-f]+):\s+(.*)", line))]


def _flops(instruction: str) -> int:
    """Operations per vector element of a packed instruction: 2 for a fused multiply-add."""
    name = instruction.split()[0].lstrip("v")
    if name.startswith(("fmadd", "fmsub", "fnmadd", "fnmsub")) and name.endswith("pd"):
        return 2
    return 1 if name in _PACKED_FLOP else 0


def counted_rk4_flops(isa: str) -> int:
    """Floating-point operations per vehicle in one RK4 step of the paper's model in the body
    frame, counted in the compiled code: the lane loop (quad_lanes.c's lanes_rk4) compiled as
    the batch library compiles it for `isa`, disassembled, and its packed add, subtract,
    multiply, divide and square-root instructions inside the loop counted (each is one
    operation on every lane of its vector; every one of them is executed every pass)."""
    import re

    code = _disassembled(isa, "count_rk4")
    # The loop over the lanes: from the target of its one backward branch to the branch.
    back = [(at, int(m[1], 16)) for at, ins in code
            if (m := re.match(r"j\w+\s+([0-9a-f]+)", ins)) and int(m[1], 16) < at]
    if len(back) != 1:
        raise RuntimeError(f"expected one loop in the counted RK4 step, found {len(back)}")
    end, start = back[0]
    return sum(_flops(ins) for at, ins in code if start <= at <= end)


def counted_euler_flops(isa: str) -> float:
    """Floating-point operations per vehicle of the Euler angles a recorded pose needs: the
    packed arithmetic of quad_lanes_euler (straight-line code over a block, its lanes unrolled;
    with AVX2, x86_euler_four_bits twice) times the vector width over the block's lanes. The
    fallback to qm_atan2 (scalar, out of line, 1 angle in 400) is not counted."""
    import re

    # With AVX2 (AVX-512's build too) the intrinsics' four lanes at a time, twice a block.
    intrinsics = "<x86_euler_four_bits>:" in _disassembly(isa)
    code = _disassembled(isa, "x86_euler_four_bits" if intrinsics
                         else f"quad_lanes_euler_{isa}")
    if any((m := re.match(r"j\w+\s+([0-9a-f]+)", ins)) and code[0][0] <= int(m[1], 16) < at
           for at, ins in code):
        raise RuntimeError(f"quad_lanes_euler_{isa} has a loop: its count is not per call")
    packed = sum(_flops(ins) for _, ins in code) * (2 if intrinsics else 1)
    if packed == 0:
        raise RuntimeError(f"quad_lanes_euler does not vectorise for {isa}")
    return packed * (4 if intrinsics else _WIDTH[isa]) / 8  # QUAD_LANES


def flop_rows(row, widest: str, rate: float) -> None:
    """Floating-point operations per vehicle-step (counted), and the share of the core's
    peak they reach at the lanes' measured rate."""
    try:
        flops = counted_rk4_flops(widest)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        row("flops per vehicle-step", "not counted", str(exc)[:80])
        return
    ghz = _cpu_ghz()
    width = _WIDTH[widest]
    # The usual peak: two vector pipes issuing a cycle, each a fused multiply-add (2 flops a
    # double) where the instruction set has one (x86-64-v3 and v4 include FMA), an add or a
    # multiply on SSE2. The lane loop issues no FMA (-ffp-contract=off keeps every rounding),
    # so on a core whose pipes all fuse, half of this is its own ceiling.
    per_cycle = 2 * width * (1 if widest == "baseline" else 2)
    peak = ghz * 1e9 * per_cycle
    achieved = flops * rate
    row(f"flops per vehicle-step, {widest}, body frame (counted in the compiled lane loop)",
        f"{flops}", f"{achieved / 1e9:.1f} GFLOP/s on 1 thread at the lanes' rate above")
    row("  fraction of one core's peak", f"{achieved / peak:.0%}",
        f"peak = 1 core x {ghz:.2f} GHz x {per_cycle} flops/cycle ({widest}: 2 pipes x "
        f"{width} doubles{' x 2 (FMA)' if widest != 'baseline' else ''}) = "
        f"{peak / 1e9:.1f} GFLOP/s; the machine's {os.cpu_count()} cores: "
        f"{peak * (os.cpu_count() or 1) / 1e9:.1f}; load {os.getloadavg()[0]:.1f}")
    try:
        euler = counted_euler_flops(widest)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        row("flops per vehicle-step of the Euler angles", "not counted", str(exc)[:80])
        return
    # A recorded pose adds at least these to a step: its ratio to the unrecorded run cannot
    # fall below 1 + euler / flops at the same efficiency, whatever the stores cost.
    row(f"flops per vehicle-step of the Euler angles a pose record needs, {widest} (counted)",
        f"{euler:.0f}", f"{euler / flops:.2f} of an RK4 step's: at equal efficiency a pose "
        f"record takes at least {1 + euler / flops:.2f}x the unrecorded run")


def _cpu_ghz() -> float:
    """The clock /proc/cpuinfo reports (the nominal one in a VM)."""
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("cpu MHz"):
            return float(line.split(":")[1]) / 1e3
    raise ValueError("no cpu MHz in /proc/cpuinfo")
