"""Building and running tests/c/fmu_harness.c, the C importer that the memory checkers and
wine run, and tests/c/test_core.c, the core alone; and the tools those tests need.

A missing tool skips its test on a developer's machine with the command that installs it,
and fails it under CI (CI=true), where .ci/run installs everything: a green CI must not
hide a run that never happened.
"""

from __future__ import annotations

import fcntl
import importlib.util
import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from quadfmu import fmu as fmu_module

ROOT = Path(__file__).resolve().parents[2]
HARNESS = ROOT / "tests" / "c" / "fmu_harness.c"  # FMI 2.0, or 3.0 with -DFMI_VERSION=3
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1", "-g"]
SANITIZERS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all",
              "-fno-omit-frame-pointer", "-g"]


def assert_harness_passed(stdout: str) -> None:
    """The harness's summary line says "N passed, 0 failed" exactly, with N > 0 (a
    substring test for "0 failed" would also accept "10 failed")."""
    summary = re.findall(r"^(\d+) passed, (\d+) failed$", stdout, re.MULTILINE)
    assert summary, f"no 'N passed, N failed' line in the harness output: {stdout[-500:]}"
    passed, failed = map(int, summary[-1])
    assert failed == 0 and passed > 0, summary[-1]


def require(available: bool, what: str, install: str) -> None:
    if available:
        return
    message = f"{what} is not available: {install}"
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


def require_zig() -> None:
    require(importlib.util.find_spec("ziglang") is not None, "zig (the ziglang package)",
            "pip install ziglang")


def sanitizer_runtimes() -> list[str]:
    """The compiler's libasan and libubsan, to preload into a Python host of a sanitized
    FMU; the test is skipped (failed under CI) without them."""
    cc = shutil.which("cc") or shutil.which("gcc")
    runtimes = [subprocess.run([cc, f"-print-file-name={name}"], capture_output=True,
                               text=True, check=True).stdout.strip()
                for name in ("libasan.so", "libubsan.so")]
    require(all(Path(r).is_file() for r in runtimes), "the sanitizer runtimes",
            "apt-get install gcc (libasan, libubsan)")
    return runtimes


def wine_command() -> list[str] | None:
    """Debian's wine64 package installs its loader outside PATH."""
    for candidate in ("wine64", "/usr/lib/wine/wine64", "wine"):
        found = shutil.which(candidate)
        if found:
            return [found]
    return None


def wine_env() -> dict[str, str]:
    """The environment wine runs in: this one, its chatter off, and the run's one prefix
    (WINEPREFIX, which tests/conftest.py sets for the run; a folder in the temp dir outside
    it). A new prefix is some 4 s and 700 MB of disk, which each wine test once paid; its
    first user makes it, under a lock, so that two never set up one prefix at once. Its
    wine server is kept (WINE_SERVER_KEPT) between the tests' wine commands: a command that
    starts one takes 0.5 s, one that finds it running 0.03 s."""
    prefix = Path(os.environ.get("WINEPREFIX")
                  or Path(tempfile.gettempdir()) / f"quadfmu-wine-{os.getuid()}")
    env = {**os.environ, "WINEPREFIX": str(prefix), "WINEDEBUG": "-all"}
    wine = wine_command()
    require(wine is not None, "wine", "apt-get install wine64")
    prefix.mkdir(parents=True, exist_ok=True)
    with open(prefix.parent / f"{prefix.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        # Exits at once (status 2) if the prefix's server runs; else starts one that
        # detaches and outlives its last client by WINE_SERVER_KEPT, so that none is left
        # behind by a run that ends without the conftest's stop_wine_server.
        started = subprocess.run([*wine_server(), f"-p{WINE_SERVER_KEPT}"], env=env,
                                 **_NO_PIPES, timeout=60).returncode == 0
        made = prefix / ".made-by-the-tests"  # (its registry is written when wine exits)
        if started or not made.is_file():
            # wineboot makes the prefix (--init, the first time) and starts the server's
            # services (explorer.exe, services.exe, ...) here, with no pipe of a test's
            # command open: they run as long as the server and would hold it open.
            log = prefix.parent / f"{prefix.name}-wineboot.log"
            with open(log, "w") as err:
                boot = subprocess.run([*wine, "wineboot", *([] if made.is_file() else
                                                            ["--init"])],
                                      env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.DEVNULL, stderr=err, timeout=300)
            assert boot.returncode == 0, f"wineboot: exit {boot.returncode}, {log}"
            made.touch()
    return env


WINE_SERVER_KEPT = 60  # seconds
# wine's server and services outlive the command that starts them: none may hold a pipe.
_NO_PIPES = {"stdin": subprocess.DEVNULL, "stdout": subprocess.DEVNULL,
             "stderr": subprocess.DEVNULL}


def wine_server() -> list[str]:
    """wine's server, beside its loader (Debian's /usr/lib/wine/wineserver64)."""
    loader = Path(wine_command()[0]).resolve()
    for candidate in (loader.with_name("wineserver64"), loader.with_name("wineserver")):
        if candidate.is_file():
            return [str(candidate)]
    return [shutil.which("wineserver") or "wineserver"]


def stop_wine_server(prefix: Path) -> None:
    """Stops the server of the prefix, if one runs (wineserver -k), at the end of a run."""
    if wine_command() is None or not prefix.is_dir():
        return
    subprocess.run([*wine_server(), "-k"], env={**os.environ, "WINEPREFIX": str(prefix)},
                   **_NO_PIPES, timeout=60)


def fmi_headers() -> Path:
    return fmu_module._build_module().fmi_headers_dir()


def guid(fmu_path: Path) -> str:
    return read_model_description(str(fmu_path)).guid


def harness_args(fmu_path: Path, repeat: int = 1) -> list[str]:
    """GUID, REPEAT and NX for the harness, from the FMU's model description."""
    md = read_model_description(str(fmu_path))
    return [md.guid, str(repeat), str(md.numberOfContinuousStates)]


def extract_binary(fmu_path: Path, platform: str, into: Path) -> Path:
    """The binary of an FMI 2.0 platform (linux64) or FMI 3.0 platform tuple (x86_64-linux)."""
    name = f"binaries/{platform}/Quadcopter{fmu_module._build_module().library_suffix(platform)}"
    with zipfile.ZipFile(fmu_path) as zf:
        zf.extract(name, into)
    return into / name


def version_flags(fmi_version: str) -> list[str]:
    """The -D that compiles tests/c/fmu_harness.c for `fmi_version` ("2.0" or "3.0")."""
    return [f"-DFMI_VERSION={fmi_version.split('.')[0]}"]


def build_host_harness(out: Path, *, sanitize: bool = False, source: Path = HARNESS,
                       fmi_version: str = "2.0") -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is required to build the FMU and its tests"
    cmd = [cc, *C_FLAGS, *version_flags(fmi_version), *(SANITIZERS if sanitize else []),
           "-isystem", str(fmi_headers()), str(source), "-o", str(out), "-ldl", "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out


# The C core test: the FMU's arithmetic flags (no fused multiply-add) and warnings, no FMI.
CORE_TEST = ROOT / "tests" / "c" / "test_core.c"
CORE_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-ffp-contract=off"]


def build_core_test(out: Path, sources: Path = ROOT / "fmu_src") -> Path:
    """tests/c/test_core.c linked with the core in `sources`/core (fmu_src/, or a mutated
    copy)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is required to build the FMU and its tests"
    build = fmu_module._build_module()
    generated = build.write_core_headers(out.parent, build.load_spec())  # quad_outputs.h
    subprocess.run([cc, *CORE_FLAGS, "-I", str(sources / "core"), "-I", str(generated),
                    str(CORE_TEST), str(sources / "core" / "quad_model.c"), "-o", str(out),
                    "-lm"],
                   check=True, capture_output=True, text=True)
    return out


def windows_executable(args: list, out: Path) -> Path:
    """`args` (flags and sources) compiled and linked into the Windows executable `out` with
    zig. Stripped (-s) as the FMUs' DLLs are: zig builds its C runtime once per strip
    setting, several CPU-minutes on first use, so an unstripped exe would build a second.
    -s comes last, after any -g in `args`, which would otherwise undo it."""
    build = fmu_module._build_module()
    subprocess.run([*build.zig_cc(), "-target", "x86_64-windows-gnu", *map(str, args), "-s",
                    "-o", str(out)], check=True, capture_output=True, text=True,
                   env=build.zig_environment(), cwd=out.parent)
    return out


def build_windows_harness(out: Path, source: Path = HARNESS, fmi_version: str = "2.0") -> Path:
    """The harness as a Windows executable."""
    return windows_executable([*C_FLAGS, "-ffp-contract=off", *version_flags(fmi_version),
                               "-isystem", fmi_headers(), source], out)


def parse_outputs(text: str) -> dict[str, float]:
    """The "cs VR VALUE" and "me VR VALUE" lines of a harness run."""
    values = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] in ("cs", "me"):
            values[f"{parts[0]} {parts[1]}"] = float(parts[2])
    return values


def run(cmd: list[str], *, env: dict | None = None, timeout: float = 300):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})
