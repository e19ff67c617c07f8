"""What the platform tests (tests/packaging/) share: an FMU's archive members, the FMI API a
binary must export, the FMU built for every platform, and tests/c/fmu_harness.c's whole life
cycle run on a Windows binary under wine beside a Linux binary natively."""

from __future__ import annotations

import zipfile
from pathlib import Path

from fmpy.validation import validate_fmu
from harness import (
    assert_harness_passed,
    build_host_harness,
    build_windows_harness,
    harness_args,
    parse_outputs,
    require_zig,
    run,
    wine_command,
    wine_env,
)

from quadfmu import fmu as fmu_module


def zip_member(archive: Path, name: str) -> bytes:
    """The bytes of `name` in an FMU or a wheel."""
    with zipfile.ZipFile(archive) as zf:
        return zf.read(name)


def assert_holds_exactly(fmu: Path, binaries: set[str]) -> None:
    """The FMU's members under binaries/ are `binaries` (no .pdb debug database, no .lib
    import library, no stray object file), and fmpy finds nothing wrong with it."""
    with zipfile.ZipFile(fmu) as zf:
        assert {n for n in zf.namelist() if n.startswith("binaries/")} == binaries
    assert validate_fmu(str(fmu)) == []


def fmi_functions(fmi_version: str) -> set[str]:
    """The functions an FMU of `fmi_version` exports: co-simulation and Model Exchange."""
    build = fmu_module._build_module()
    if fmi_version == "3.0":
        return set(build.FMI3_FUNCTIONS)
    return set(build.FMI2_CS_FUNCTIONS) | set(build.FMI2_ME_FUNCTIONS)


def all_platforms_fmu(folder: Path, fmi_version: str) -> Path:
    """Quadcopter.fmu for every platform of `fmi_version`, cross-compiled with zig."""
    require_zig()
    return fmu_module.build(folder / "Quadcopter.fmu", platforms="all", fmi_version=fmi_version)


def life_cycle_on_windows_and_linux(windows: tuple[Path, Path], linux: tuple[Path, Path],
                                    tmp_path: Path, fmi_version: str = "2.0"):
    """The harness's outputs ("cs VR" / "me VR" -> value) from a Windows binary under wine
    and a Linux binary natively, each (binary, the FMU it came from), each run having passed
    every check."""
    env = wine_env()
    exe = build_windows_harness(tmp_path / "fmu_harness.exe", fmi_version=fmi_version)
    on_windows = run([*wine_command(), str(exe), str(windows[0]), *harness_args(windows[1])],
                     env=env)
    assert on_windows.returncode == 0, on_windows.stdout[-3000:] + on_windows.stderr[-3000:]
    assert_harness_passed(on_windows.stdout)
    host = build_host_harness(tmp_path / "fmu_harness", fmi_version=fmi_version)
    on_linux = run([str(host), str(linux[0]), *harness_args(linux[1])])
    assert on_linux.returncode == 0, on_linux.stdout[-3000:]
    assert_harness_passed(on_linux.stdout)
    return parse_outputs(on_windows.stdout), parse_outputs(on_linux.stdout)
