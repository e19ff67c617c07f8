"""The FMU for every FMI 2.0 platform (build_fmu.py --platforms all, cross-compiled with zig):
each binary's format and exports read from its headers, the Windows DLL run under wine, and
the FMU's sources rebuilt by fmpy's own build step."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
from binary_formats import (
    CPU_ARM64,
    CPU_X86_64,
    glibc_version,
    kind,
    read_elf,
    read_macho,
    read_pe,
    read_universal,
)
from fmpy import extract, simulate_fmu
from harness import extract_binary, require, require_zig
from platforms import (
    assert_holds_exactly,
    fmi_functions,
    life_cycle_on_windows_and_linux,
    zip_member,
)

from quadfmu import fmu as fmu_module

BINARIES = {
    "binaries/linux64/Quadcopter.so",
    "binaries/win64/Quadcopter.dll",
    "binaries/darwin64/Quadcopter.dylib",
}
NAMES = ["X", "Y", "Z", "phi", "theta", "psi", "Xdot", "p", "q", "r", "qw", "qx", "qy", "qz"]
START = {"n1": 3759.0, "n3": 3761.0, "n2": 3762.0, "Z": 1.0, "r": 0.3, "Xdot": 0.5}


def test_fmu_holds_one_binary_per_platform_and_nothing_else(all_fmu):
    assert_holds_exactly(all_fmu, BINARIES)


def test_linux64_is_an_elf_shared_object_that_loads_with_glibc_2_17(all_fmu):
    elf = read_elf(zip_member(all_fmu, "binaries/linux64/Quadcopter.so"))
    assert (elf.machine, elf.type) == (62, 3)  # x86-64, ET_DYN
    assert fmi_functions("2.0") <= elf.exports
    assert not any(name.startswith("quad_") for name in elf.exports)
    assert set(elf.needed) <= {"libc.so.6", "libm.so.6"}
    # glibc 2.17 (2012, RHEL/CentOS 7) is the oldest the build targets.
    assert glibc_version(elf.versions) <= (2, 17), sorted(elf.versions)


def test_win64_is_a_dll_exporting_exactly_the_fmi2_api(all_fmu):
    pe = read_pe(zip_member(all_fmu, "binaries/win64/Quadcopter.dll"))
    assert pe.machine == 0x8664 and pe.is_dll
    assert pe.exports == fmi_functions("2.0")
    # Only Windows' own libraries: the C runtime (UCRT) and the kernel, no MinGW DLLs.
    for dll in pe.imports:
        assert dll.lower() == "kernel32.dll" or dll.lower().startswith("api-ms-win-crt-"), dll


def test_darwin64_is_one_universal_library_for_x86_64_and_arm64(all_fmu):
    data = zip_member(all_fmu, "binaries/darwin64/Quadcopter.dylib")
    assert kind(data) == "macho-universal"
    slices = read_universal(data)
    assert sorted(cpu for cpu, *_ in slices) == sorted([CPU_X86_64, CPU_ARM64])
    for cpu, offset, size, align in slices:
        assert offset % (1 << align) == 0 and offset + size <= len(data)
        macho = read_macho(data[offset:offset + size])
        assert macho.cputype == cpu and macho.filetype == 6  # MH_DYLIB
        assert macho.install_name == "@rpath/Quadcopter.dylib"
        assert macho.min_os == (11, 0, 0)
        assert macho.libraries == ["/usr/lib/libSystem.B.dylib"]
        assert fmi_functions("2.0") <= macho.exports
        assert not any(name.startswith("quad_") for name in macho.exports)
        if cpu == CPU_ARM64:
            assert macho.signed  # Apple silicon loads no unsigned code, not even ad hoc


def test_all_platforms_build_is_byte_identical(all_fmu, tmp_path, no_build_cache):
    again = fmu_module.build(tmp_path / "again.fmu", platforms="all")
    assert hashlib.sha256(again.read_bytes()).digest() == \
        hashlib.sha256(all_fmu.read_bytes()).digest()


def test_zig_linux64_binary_computes_what_the_host_build_does(all_fmu, fmu_path):
    zig = simulate_fmu(str(all_fmu), stop_time=2.0, output_interval=0.01, start_values=START,
                       output=NAMES)
    host = simulate_fmu(str(fmu_path), stop_time=2.0, output_interval=0.01, start_values=START,
                        output=NAMES)
    for name in NAMES:
        # Two compilers (gcc, zig's clang), both IEEE double without contraction
        # (-ffp-contract=off) and the same glibc libm at run time: bit for bit.
        np.testing.assert_array_equal(zig[name], host[name], err_msg=name)


def test_win64_dll_runs_a_full_life_cycle_under_wine(all_fmu, tmp_path):
    on_windows, on_linux = life_cycle_on_windows_and_linux(
        (extract_binary(all_fmu, "win64", tmp_path), all_fmu),
        (extract_binary(all_fmu, "linux64", tmp_path), all_fmu), tmp_path)
    assert on_windows.keys() == on_linux.keys() and len(on_linux) == 46
    # The same code under two C runtimes (wine's UCRT, glibc): bit for bit, since its sin,
    # cos and atan2 are quad_math.h's, not the C runtime's (which differ in the last bit).
    assert on_windows == on_linux


def test_sources_rebuild_with_fmpys_build_step(fmu_path, tmp_path):
    from fmpy.build import build_platform_binary

    require(shutil.which("cmake") is not None, "cmake (fmpy's build step)",
            "apt-get install cmake")
    unzipdir = Path(extract(str(fmu_path), unzipdir=str(tmp_path / "rebuilt")))
    shutil.rmtree(unzipdir / "binaries")
    build_platform_binary(unzipdir, build_dir=None)
    assert (unzipdir / "binaries" / "linux64" / "Quadcopter.so").is_file()
    for fmi_type in ("CoSimulation", "ModelExchange"):
        rebuilt = simulate_fmu(str(unzipdir), fmi_type=fmi_type, stop_time=2.0,
                               output_interval=0.01, start_values=START, output=NAMES,
                               relative_tolerance=1e-10)
        original = simulate_fmu(str(fmu_path), fmi_type=fmi_type, stop_time=2.0,
                                output_interval=0.01, start_values=START, output=NAMES,
                                relative_tolerance=1e-10)
        for name in NAMES:
            # fmpy's CMake build uses its own flags (-O3, no -ffp-contract=off): on a CPU
            # with fused multiply-add the compiler may contract a*b+c and change last bits,
            # which 200 steps grow to far below 1e-9.
            assert np.max(np.abs(rebuilt[name] - original[name])) < 1e-9, (fmi_type, name)


def test_batch_library_cross_compiles_for_apple_silicon(tmp_path):
    """The lane-blocked batch core and the gym env, built through zig for arm64 macOS: a signed
    Mach-O dylib for arm64 exporting the batch and gym calls, its one stepper named NEON."""
    require_zig()
    build = fmu_module._build_module()
    out = tmp_path / build.cross_batch_library_name("aarch64-macos.11.0")
    build.build_batch_library(out, zig_target="aarch64-macos.11.0")
    data = out.read_bytes()
    macho = read_macho(data)
    assert macho.cputype == CPU_ARM64 and macho.filetype == 6  # MH_DYLIB
    assert macho.signed  # Apple silicon loads no unsigned code
    assert {"quad_batch_run", "quad_batch_keys", "quad_batch_isa_name", "quad_gym_step",
            "quad_gym_reset"} <= macho.exports
    assert not any(name.startswith("phys_") for name in macho.exports)
    assert b"baseline (arm64, NEON)" in data and b"avx512" not in data
