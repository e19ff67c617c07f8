"""The pose record's Euler angles against a vector libm's (a row of benchmarks/run.py): the
batch core's AVX2 kernel, which gives phys_euler_from_quat's bits, timed side by side with the
same arguments through glibc's vector atan2 (libmvec, glibc 2.35 and later), which does not,
by euler_timing.c."""

from __future__ import annotations

import os
from pathlib import Path

from bench_flops import stage_lane_sources

HERE = Path(__file__).resolve().parent


def _timings(passes: int) -> list[list[str]]:
    """euler_timing.c built with the lane loops' flags for x86-64-v3 and linked with libmvec
    (kept, as the build's libraries are, where QUADFMU_BUILD_CACHE names a folder), then run
    for the benchmark's attitudes and for any: its printed numbers, for each."""
    import shutil
    import subprocess
    import tempfile

    import quadfmu_build
    from quadfmu_build.build_cache import cached_build

    with tempfile.TemporaryDirectory(prefix="quadfmu-euler-timing-") as folder:
        tmp = Path(folder)
        flags = stage_lane_sources(tmp, [quadfmu_build.EULER_LANE_SOURCE])
        shutil.copyfile(HERE / "euler_timing.c", tmp / "euler_timing.c")
        compile_timer = ["gcc", *flags, "-D_POSIX_C_SOURCE=199309L", "-march=x86-64-v3",
                         "-DQUAD_LANES_ISA=avx2", "-I", ".", "euler_timing.c", "-o",
                         "euler_timing", "-lmvec", "-lm"]
        cached_build([compile_timer], tmp, tmp / "euler_timing",
                     lambda cmd: subprocess.run(cmd, cwd=tmp, check=True, capture_output=True))
        (tmp / "euler_timing").chmod(0o755)  # a cached copy comes back without the bit
        return [subprocess.run([str(tmp / "euler_timing"), attitudes, str(passes)],
                               capture_output=True, text=True, check=True).stdout.split()
                for attitudes in ("level", "any")]


def euler_rows(row, quick: bool, widest: str, unrecorded_ns: float) -> None:
    """ns a vehicle for the Euler angles, the bits and glibc's, at the benchmark's attitudes and
    at any; and what each is of the unrecorded run's vehicle-step (unrecorded_ns)."""
    import subprocess

    what = "Euler angles against glibc's vector atan2"
    if widest not in ("avx2", "avx512"):
        row(what, "not measured", f"the kernel compared is AVX2's; the widest here is {widest}")
        return
    try:
        timings = _timings(40 if quick else 320)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = (getattr(exc, "stderr", None) or b"").decode(errors="replace").strip()
        row(what, "not measured", "euler_timing.c did not build or run (it needs gcc and "
            f"glibc 2.35's libmvec): {detail[-60:] or exc}")
        return
    for out, label in zip(timings, ("the benchmark's attitudes", "any attitude"), strict=True):
        bits, libm, slower = float(out[0]), float(out[1]), float(out[2])
        ours_off, libm_off, total = int(out[3]), int(out[4]), int(out[5])
        row(f"Euler angles, {label}: the bits (AVX2) / glibc's vector atan2",
            f"{bits:.1f} / {libm:.1f} ns",
            f"a vehicle; the bits take {slower:.2f}x glibc's (median of side-by-side ratios), "
            f"whose angles differ from the bits in {libm_off / total:.0%} of {total} (ours in "
            f"{ours_off}); timed apart, {bits / unrecorded_ns:.2f}x / {libm / unrecorded_ns:.2f}x"
            f" an unrecorded vehicle-step ({unrecorded_ns:.1f} ns): a pose record through "
            f"glibc's would take {1 + libm / unrecorded_ns:.2f}x before any store; load "
            f"{os.getloadavg()[0]:.1f}")
