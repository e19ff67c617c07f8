"""The FMI 3.0 FMU on every platform (build_fmu.py --fmi 3.0 --platforms all, zig) and under
the memory checker: FMI 3.0's platform tuples, each binary's format and exports read from its
headers, the whole life cycle of tests/c/fmu_harness.c (built with -DFMI_VERSION=3) under
valgrind and, as a Windows executable with the Windows DLL, under wine."""

from __future__ import annotations

import shutil

from binary_formats import CPU_ARM64, CPU_X86_64, kind, read_elf, read_macho, read_pe
from harness import (
    assert_harness_passed,
    build_host_harness,
    extract_binary,
    harness_args,
    require,
    run,
)
from platforms import (
    assert_holds_exactly,
    fmi_functions,
    life_cycle_on_windows_and_linux,
    zip_member,
)

BINARIES = {
    "binaries/x86_64-linux/Quadcopter.so",
    "binaries/x86_64-windows/Quadcopter.dll",
    "binaries/x86_64-darwin/Quadcopter.dylib",
    "binaries/aarch64-darwin/Quadcopter.dylib",
}


def test_fmi3_fmu_holds_one_binary_per_platform_tuple(all_fmu3):
    assert_holds_exactly(all_fmu3, BINARIES)


def test_fmi3_binaries_export_the_whole_fmi3_api_and_nothing_of_the_core(all_fmu3):
    elf = read_elf(zip_member(all_fmu3, "binaries/x86_64-linux/Quadcopter.so"))
    assert fmi_functions("3.0") <= elf.exports
    assert not any(n.startswith("fmi2") for n in elf.exports)
    assert not any(name.startswith(("quad_", "glue_", "fmu_")) for name in elf.exports)
    pe = read_pe(zip_member(all_fmu3, "binaries/x86_64-windows/Quadcopter.dll"))
    assert pe.machine == 0x8664 and pe.is_dll and pe.exports == fmi_functions("3.0")
    for tuple_, cpu in (("x86_64-darwin", CPU_X86_64), ("aarch64-darwin", CPU_ARM64)):
        data = zip_member(all_fmu3, f"binaries/{tuple_}/Quadcopter.dylib")
        # FMI 3.0: one architecture per folder, so a thin library each, not a universal one.
        assert kind(data) == "macho"
        macho = read_macho(data)
        assert macho.cputype == cpu and macho.filetype == 6  # MH_DYLIB
        assert fmi_functions("3.0") <= macho.exports
        assert macho.min_os == (11, 0, 0)
        if cpu == CPU_ARM64:
            assert macho.signed


def test_valgrind_finds_no_error_and_no_leak_in_a_full_fmi3_life_cycle(fmu3_path, tmp_path):
    valgrind = shutil.which("valgrind")
    require(valgrind is not None, "valgrind", "apt-get install valgrind")
    harness = build_host_harness(tmp_path / "fmu3_harness", fmi_version="3.0")
    binary = extract_binary(fmu3_path, "x86_64-linux", tmp_path)
    out = run([valgrind, "--error-exitcode=99", "--leak-check=full",
               "--errors-for-leak-kinds=definite,indirect", str(harness), str(binary),
               *harness_args(fmu3_path, 2)])
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert_harness_passed(out.stdout)


def test_fmi3_windows_dll_runs_a_full_life_cycle_under_wine(all_fmu3, tmp_path):
    on_windows, on_linux = life_cycle_on_windows_and_linux(
        (extract_binary(all_fmu3, "x86_64-windows", tmp_path), all_fmu3),
        (extract_binary(all_fmu3, "x86_64-linux", tmp_path), all_fmu3), tmp_path, "3.0")
    assert on_windows.keys() == on_linux.keys() and len(on_linux) == 46
    # As for FMI 2.0: bit for bit, on quad_math.h's sin, cos and atan2.
    assert on_windows == on_linux
