"""The FMI 3.0 FMU on every platform (build_fmu.py --fmi 3.0 --platforms all, zig) and under
the memory checker: FMI 3.0's platform tuples, each binary's format and exports read from its
headers, the whole life cycle of tests/c/fmu3_harness.c under valgrind and, as a Windows
executable with the Windows DLL, under wine."""

from __future__ import annotations

import shutil
import zipfile

import pytest
from binary_formats import CPU_ARM64, CPU_X86_64, kind, read_elf, read_macho, read_pe
from fmpy.validation import validate_fmu
from harness import (
    HARNESS3,
    assert_harness_passed,
    build_host_harness,
    build_windows_harness,
    extract_binary,
    harness_args,
    parse_outputs,
    require,
    require_zig,
    run,
    wine_command,
)

from quadfmu import fmu as fmu_module

BINARIES = {
    "binaries/x86_64-linux/Quadcopter.so",
    "binaries/x86_64-windows/Quadcopter.dll",
    "binaries/x86_64-darwin/Quadcopter.dylib",
    "binaries/aarch64-darwin/Quadcopter.dylib",
}


def fmi3_functions() -> set[str]:
    return set(fmu_module._build_module().FMI3_FUNCTIONS)


@pytest.fixture(scope="module")
def all_fmu3(tmp_path_factory):
    require_zig()
    return fmu_module.build(tmp_path_factory.mktemp("all3") / "Quadcopter.fmu",
                            platforms="all", fmi_version="3.0")


def read(fmu_path, name) -> bytes:
    with zipfile.ZipFile(fmu_path) as zf:
        return zf.read(name)


def test_fmi3_fmu_holds_one_binary_per_platform_tuple(all_fmu3):
    with zipfile.ZipFile(all_fmu3) as zf:
        binaries = {n for n in zf.namelist() if n.startswith("binaries/")}
    assert binaries == BINARIES
    assert validate_fmu(str(all_fmu3)) == []


def test_fmi3_binaries_export_the_whole_fmi3_api_and_nothing_of_the_core(all_fmu3):
    elf = read_elf(read(all_fmu3, "binaries/x86_64-linux/Quadcopter.so"))
    assert fmi3_functions() <= elf.exports and not any(n.startswith("fmi2") for n in elf.exports)
    assert not any(name.startswith(("quad_", "glue_", "fmu_")) for name in elf.exports)
    pe = read_pe(read(all_fmu3, "binaries/x86_64-windows/Quadcopter.dll"))
    assert pe.machine == 0x8664 and pe.is_dll and pe.exports == fmi3_functions()
    for tuple_, cpu in (("x86_64-darwin", CPU_X86_64), ("aarch64-darwin", CPU_ARM64)):
        data = read(all_fmu3, f"binaries/{tuple_}/Quadcopter.dylib")
        # FMI 3.0: one architecture per folder, so a thin library each, not a universal one.
        assert kind(data) == "macho"
        macho = read_macho(data)
        assert macho.cputype == cpu and macho.filetype == 6  # MH_DYLIB
        assert fmi3_functions() <= macho.exports
        assert macho.min_os == (11, 0, 0)
        if cpu == CPU_ARM64:
            assert macho.signed


def test_valgrind_finds_no_error_and_no_leak_in_a_full_fmi3_life_cycle(fmu3_path, tmp_path):
    valgrind = shutil.which("valgrind")
    require(valgrind is not None, "valgrind", "apt-get install valgrind")
    harness = build_host_harness(tmp_path / "fmu3_harness", source=HARNESS3)
    binary = extract_binary(fmu3_path, "x86_64-linux", tmp_path)
    out = run([valgrind, "--error-exitcode=99", "--leak-check=full",
               "--errors-for-leak-kinds=definite,indirect", str(harness), str(binary),
               *harness_args(fmu3_path, 2)])
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert_harness_passed(out.stdout)


def test_fmi3_windows_dll_runs_a_full_life_cycle_under_wine(all_fmu3, tmp_path):
    wine = wine_command()
    require(wine is not None, "wine", "apt-get install wine64")
    dll = extract_binary(all_fmu3, "x86_64-windows", tmp_path)
    exe = build_windows_harness(tmp_path / "fmu3_harness.exe", source=HARNESS3)
    out = run([*wine, str(exe), str(dll), *harness_args(all_fmu3)],
              env={"WINEPREFIX": str(tmp_path / "wine"), "WINEDEBUG": "-all"})
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert_harness_passed(out.stdout)
    native = run([str(build_host_harness(tmp_path / "fmu3_harness", source=HARNESS3)),
                  str(extract_binary(all_fmu3, "x86_64-linux", tmp_path)),
                  *harness_args(all_fmu3)])
    assert native.returncode == 0, native.stdout[-3000:]
    on_windows, on_linux = parse_outputs(out.stdout), parse_outputs(native.stdout)
    assert on_windows.keys() == on_linux.keys() and len(on_linux) == 46
    # As for FMI 2.0: bit for bit, on quad_math.h's sin, cos and atan2.
    assert on_windows == on_linux
