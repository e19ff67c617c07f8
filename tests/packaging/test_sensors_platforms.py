"""QuadSensors.fmu built for Windows (zig) and run under wine gives Linux's bits: the same
seed, the same made-up flight, every output every 100 ms compared as the hex of its bits
(tests/c/sensors_harness.c). Its noise comes from the project's own generator and log, not
the C runtime's, which differ between glibc and the UCRT."""

from __future__ import annotations

import zipfile

from fmpy import read_model_description
from harness import (
    build_host_harness,
    build_windows_harness,
    require,
    require_zig,
    run,
    wine_command,
    wine_env,
)

import quadfmu_build

HARNESS = quadfmu_build.ROOT / "tests" / "c" / "sensors_harness.c"


def extract(fmu, name, into):
    with zipfile.ZipFile(fmu) as zf:
        zf.extract(name, into)
    return into / name


def test_the_windows_fmu_under_wine_gives_the_linux_fmus_bits(tmp_path):
    wine = wine_command()
    require(wine is not None, "wine", "apt-get install wine64")
    require_zig()
    fmu = quadfmu_build.build(tmp_path / "QuadSensors.fmu", model_toml=quadfmu_build.SENSORS_TOML,
                          platforms="host,win64")
    guid = read_model_description(str(fmu)).guid
    linux = run([str(build_host_harness(tmp_path / "sensors_harness", source=HARNESS)),
                 str(extract(fmu, "binaries/linux64/QuadSensors.so", tmp_path)), guid])
    assert linux.returncode == 0, linux.stdout + linux.stderr
    exe = build_windows_harness(tmp_path / "sensors_harness.exe", source=HARNESS)
    windows = run([*wine, str(exe), str(extract(fmu, "binaries/win64/QuadSensors.dll",
                                                 tmp_path)), guid],
                  env=wine_env())
    assert windows.returncode == 0, windows.stdout + windows.stderr
    lines = linux.stdout.splitlines()
    assert lines[-1] == "done" and len(lines) == 21 * 23 + 1  # 21 reads of 23 outputs
    assert windows.stdout.splitlines() == lines
    # The outputs moved: the made-up flight and the noise are in them.
    assert len(set(lines)) > 300
