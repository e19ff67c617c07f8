"""quadfmu installed as a user installs it: the sdist, the four platform wheels built from it
by zig with no system C compiler on PATH, each wheel's contents and tags (and auditwheel's
verdict on the Linux ones), a fresh virtual environment outside the repository that runs
the CLI, fmpy and the batch path with the results of the editable install, the same from the
sdist, and the Windows wheel's FMU and batch library under wine bit for bit the Linux one's.

No network at test time: a fresh venv gets its dependencies from this test's environment
through a .pth file naming its site-packages (pip then installs the wheel with --no-index,
resolving its dependencies against them), and builds use this environment's setuptools and
ziglang (--no-build-isolation). Each wheel is built once per session.
"""

from __future__ import annotations

import io
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from binary_formats import (
    CPU_ARM64,
    CPU_X86_64,
    glibc_version,
    read_elf,
    read_macho,
    read_pe,
    read_universal,
)
from harness import require, require_zig, windows_executable, wine_command, wine_env
from platforms import life_cycle_on_windows_and_linux

from quadfmu import fmu as fmu_module
from quadfmu.fmu import system

ROOT = Path(__file__).resolve().parents[2]
BATCH_HARNESS = ROOT / "tests" / "c" / "batch_harness.c"
COMPILERS = ("cc", "gcc", "clang", "c99", "zig", "tcc")
# The wheel this machine installs (CI: Linux x86_64).
HOST = "manylinux2014_x86_64"
ELF_MACHINES = {"manylinux2014_x86_64": 62, "manylinux2014_aarch64": 183}  # EM_X86_64, EM_AARCH64

pytestmark = pytest.mark.skipif(
    not (sys.platform.startswith("linux") and platform.machine() == "x86_64"),
    reason="the wheels are built and checked on Linux x86_64 (CI's machine)")


def build_module():
    return fmu_module._build_module()


def run(cmd, *, env=None, cwd=None, timeout=600) -> subprocess.CompletedProcess:
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env,
                            cwd=cwd, timeout=timeout)
    assert result.returncode == 0, (cmd, result.stdout[-3000:], result.stderr[-3000:])
    return result


def user_env(*path_dirs: Path) -> dict[str, str]:
    """The environment of a user's shell with only path_dirs on PATH: no C compiler, no
    PYTHONPATH into this checkout, no FMU named from outside."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "CC", "QUADFMU_FMU", "VIRTUAL_ENV", "PYTHONHOME")}
    env["PATH"] = os.pathsep.join(str(d) for d in path_dirs)
    for name in COMPILERS:
        assert shutil.which(name, path=env["PATH"]) is None, name
    return env


@pytest.fixture(scope="session")
def tools(tmp_path_factory) -> Path:
    """A PATH folder with fmpy's command alone: a tool beside quadfmu, not part of it."""
    folder = tmp_path_factory.mktemp("tools")
    (folder / "fmpy").symlink_to(Path(sys.executable).parent / "fmpy")
    return folder


@pytest.fixture(scope="session")
def sdist(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sdist")
    run([sys.executable, "-c", "import sys; from setuptools import build_meta; "
         "build_meta.build_sdist(sys.argv[1])", out], cwd=ROOT)
    (archive,) = out.glob("quadfmu-*.tar.gz")
    return archive


@pytest.fixture(scope="session")
def builds(sdist, tmp_path_factory, tools) -> dict[str, object]:
    """What takes time, two jobs at a time (the machine's two cores): `pip install` of the
    sdist into a fresh venv, which builds this machine's wheel with zig and no system
    compiler (kept from pip's cache: the host's wheel of the tests below); the other wheel
    platforms' wheels, built from the sdist the same way with --plat-name; the editable
    install's session to compare with."""
    require_zig()
    out = tmp_path_factory.mktemp("wheels")
    env = user_env(tools)

    def wheel(tag: str) -> Path:
        run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-index",
             "--no-build-isolation", "--no-cache-dir", f"-C--build-option=--plat-name={tag}",
             "-w", out / tag, sdist], env=env, cwd=out)
        (found,) = (out / tag).glob("*.whl")
        return found

    def sdist_venv() -> tuple[Path, Path]:
        bin_dir = fresh_venv(tmp_path_factory.mktemp("sdist-venv") / "venv")
        cache = out / "pip-cache"
        install(bin_dir, sdist, tools, "--no-build-isolation", "--cache-dir", str(cache))
        (built,) = cache.glob("wheels/**/*.whl")
        return bin_dir, Path(shutil.copy(built, out))

    def editable() -> dict[str, object]:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        env.pop("QUADFMU_FMU", None)
        return user_session(env, [sys.executable, "-m", "quadfmu"],
                            tmp_path_factory.mktemp("editable") / "work")

    others = [tag for tag in build_module().WHEEL_PLATFORMS if tag != HOST]
    jobs = {"sdist venv": sdist_venv, "editable": editable,
            **{tag: (lambda tag=tag: wheel(tag)) for tag in others}}
    with ThreadPoolExecutor(2) as pool:
        futures = {name: pool.submit(job) for name, job in jobs.items()}
        done = {name: future.result() for name, future in futures.items()}
    done["sdist venv"], done[HOST] = done["sdist venv"]
    return done


@pytest.fixture(scope="session")
def wheels(builds) -> dict[str, Path]:
    return {tag: builds[tag] for tag in build_module().WHEEL_PLATFORMS}


@pytest.fixture(scope="session")
def editable_session(builds) -> dict[str, object]:
    """The user's session run from the editable install (this checkout on PYTHONPATH)."""
    return builds["editable"]


def fresh_venv(folder: Path) -> Path:
    """A new virtual environment whose site-packages reach this one's (a .pth file), so that
    it has quadfmu's dependencies without a download, and no quadfmu."""
    run([sys.executable, "-m", "venv", "--without-pip", folder])
    site = Path(sysconfig.get_paths(vars={"base": str(folder), "platbase": str(folder)})["purelib"])
    (site / "_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return folder / "bin"


def install(bin_dir: Path, target: Path, tools: Path, *extra: str) -> None:
    """pip install TARGET into the venv, its dependencies resolved against those it reaches,
    with nothing downloaded (--no-index) and no compiler on PATH."""
    cache = [] if "--cache-dir" in extra else ["--no-cache-dir"]
    run([sys.executable, "-m", "pip", "--python", bin_dir / "python", "install", "-q",
         "--no-index", *cache, *extra, target], env=user_env(tools))


def site_packages(bin_dir: Path, env: dict[str, str]) -> Path:
    """Where the venv's python imports quadfmu from (run outside the checkout, whose
    quadfmu/ would come first on sys.path)."""
    code = "import quadfmu, pathlib; print(pathlib.Path(quadfmu.__file__).parent.parent)"
    return Path(run([bin_dir / "python", "-c", code], env=env, cwd=bin_dir).stdout.strip())


def user_session(env: dict[str, str], quadfmu: list[str], work: Path) -> dict[str, object]:
    """What the README has a user run, from `work` (outside the repository): the paper's
    report, Table 1's case 2, fmpy on `quadfmu fmu-path`'s FMU, and a sweep (the batch
    library)."""
    work.mkdir()
    out: dict[str, object] = {}
    out["fmu_path"] = Path(run([*quadfmu, "fmu-path"], env=env, cwd=work).stdout.strip())
    run([*quadfmu, "paper", "--out", "paper", "--quiet"], env=env, cwd=work)

    def read(name: str) -> str:  # the report names the FMU it ran: where it is differs
        return (work / "paper" / name).read_text().replace(str(out["fmu_path"]), "FMU")

    out["report"] = read("report.md")
    out["figures"] = json.loads(read("figures.json"))
    out["simulate"] = run([*quadfmu, "simulate", "--case", "2"], env=env, cwd=work).stdout
    shell = " ".join(quadfmu)
    run(["/bin/bash", "-c", f'fmpy simulate "$({shell} fmu-path)" --start-values n2 3759 n4 3761 '
         "--output-file case2.csv"], env=env, cwd=work)
    out["fmpy"] = (work / "case2.csv").read_text()
    run([*quadfmu, "sweep", "--vary", "m=5%", "--samples", "20", "--case", "2", "--stop-time",
         "1", "--out", "sweep", "--no-progress"], env=env, cwd=work)
    import pyarrow.parquet as pq

    out["sweep"] = pq.read_table(work / "sweep" / "summary.parquet").to_pydict()
    return out


def assert_same_session(session: dict, editable: dict, site: Path) -> None:
    # The FMU and the library are the installed ones, inside the venv's quadfmu.
    assert session["fmu_path"].is_relative_to(site / "quadfmu" / fmu_module.ARTEFACTS)
    assert editable["fmu_path"] == fmu_module.DIST / "Quadcopter.fmu"
    # zig's build and the system compiler's: both without contraction (-ffp-contract=off), on
    # the same glibc libm at run time, so every printed digit and every sweep value agree.
    for key in ("report", "figures", "simulate", "fmpy", "sweep"):
        assert session[key] == editable[key], key
    assert len(session["sweep"]["run"]) == 20 and not any(session["sweep"]["failed"])


# ---- the sdist and the wheels' contents -------------------------------------------------


def test_sdist_carries_the_build_code_and_sources_and_no_binaries(sdist):
    with tarfile.open(sdist) as tar:
        names = {Path(*Path(n).parts[1:]).as_posix() for n in tar.getnames()}
    c_sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fmu_src").rglob("*")
                 if p.is_file()}
    build_code = {p.relative_to(ROOT).as_posix() for p in (ROOT / "quadfmu_build").glob("*.py")}
    assert {"build_fmu.py", "setup.py", "pyproject.toml", "docs/conventions.md",
            "quadfmu/fmu/__init__.py", *c_sources, *build_code} <= names
    built = {n for n in names if n.endswith((".so", ".dll", ".dylib", ".fmu", ".ssp"))}
    assert not built and not any(fmu_module.ARTEFACTS in n for n in names)


@pytest.mark.parametrize("tag", ["manylinux2014_x86_64", "manylinux2014_aarch64", "win_amd64",
                                 "macosx_11_0_universal2"])
def test_wheel_is_tagged_for_its_platform_and_carries_every_artefact_for_it(wheels, tag):
    build = build_module()
    wheel = wheels[tag]
    assert wheel.name == f"quadfmu-0.1.0-py3-none-{tag}.whl"
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        info = zf.read("quadfmu-0.1.0.dist-info/WHEEL").decode()
        manifest = json.loads(zf.read(f"quadfmu/{fmu_module.ARTEFACTS}/manifest.json"))
        members = {n: zf.read(n) for n in names if f"/{fmu_module.ARTEFACTS}/" in n}
    # One tag, for every Python 3: the libraries are loaded through ctypes, not imported.
    assert re.findall(r"^Tag: (.*)$", info, re.M) == [f"py3-none-{tag}"]
    assert "Root-Is-Purelib: false" in info
    # What the build code says a build for this platform makes, and nothing else.
    expected = [a.describe() for a in build.artefacts(tag, systems=system.ssp_artefacts())]
    assert manifest["artefacts"] == expected
    assert set(members) == {f"quadfmu/{fmu_module.ARTEFACTS}/{p}"
                            for p in [*(a["path"] for a in expected), "manifest.json"]}
    assert not any(n.startswith(("fmu_src/", "build_fmu")) for n in names)
    binaries_dir, _ = build.WHEEL_PLATFORMS[tag]
    suffix = build.SUFFIXES[binaries_dir]
    libraries = {}
    for entry in expected:
        data = members[f"quadfmu/{fmu_module.ARTEFACTS}/{entry['path']}"]
        if entry["kind"] == "fmu":
            # This platform's binaries alone: FMI 2.0's folder, or FMI 3.0's platform tuples.
            folders = [folder for folder, _ in build.binary_folders(build.parse_platforms(tag),
                                                               entry["fmi_version"])]
            with zipfile.ZipFile(io.BytesIO(data)) as fmu:
                binaries = sorted(n for n in fmu.namelist() if n.startswith("binaries/"))
                assert binaries == sorted(f"binaries/{folder}/{entry['model']}{suffix}"
                                          for folder in folders)
                libraries.update({f"{entry['path']}:{n}": fmu.read(n) for n in binaries})
        elif entry["kind"] == "batch library":
            assert entry["path"] == "libquadbatch" + suffix
            libraries[entry["path"]] = data
    assert any(name.startswith("libquadbatch") for name in libraries)
    for name, data in libraries.items():
        if tag in ELF_MACHINES:
            elf = read_elf(data)
            assert elf.machine == ELF_MACHINES[tag], name
            assert glibc_version(elf.versions) <= (2, 17), (name, sorted(elf.versions))
        elif tag == "win_amd64":
            assert read_pe(data).machine == 0x8664, name
        elif "-darwin/" in name:  # an FMI 3.0 binary: one architecture, named by its folder
            cpu = CPU_ARM64 if "aarch64-darwin/" in name else CPU_X86_64
            assert read_macho(data).cputype == cpu, name
        else:
            assert sorted(c for c, *_ in read_universal(data)) == sorted(
                [CPU_X86_64, CPU_ARM64]), name


def test_wheel_installs_quadfmu_alone_with_the_viewer_folder_inside_it(wheels):
    # The folder viewer/ goes in as quadfmu/viewer/: nothing of a generic name (`viewer`)
    # lands in site-packages beside quadfmu.
    with zipfile.ZipFile(wheels[HOST]) as zf:
        names = zf.namelist()
    assert {n.split("/")[0] for n in names} == {"quadfmu", "quadfmu_build",
                                               "quadfmu-0.1.0.dist-info"}
    inside = {n.removeprefix("quadfmu/viewer/") for n in names if n.startswith("quadfmu/viewer/")}
    assert inside == {p.name for p in (ROOT / "viewer").glob("*.py")}


@pytest.mark.parametrize("tag", ["manylinux2014_x86_64", "manylinux2014_aarch64"])
def test_auditwheel_finds_linux_wheel_consistent_with_manylinux2014(wheels, tag):
    auditwheel = Path(sys.executable).parent / "auditwheel"
    require(auditwheel.is_file(), "auditwheel", "pip install auditwheel (the dev extra)")
    out = run([auditwheel, "show", wheels[tag]]).stdout
    text = " ".join(out.split())
    found = re.search(r'consistent with the following platform tag: "manylinux_(\d+)_(\d+)_(\w+)"',
                      text)
    assert found, text
    # manylinux2014 is glibc 2.17: auditwheel's tag may name an older glibc, never a newer.
    assert (int(found[1]), int(found[2])) <= (2, 17) and found[3] == tag.split("_", 1)[1]
    # Nothing to bundle: the batch library takes only glibc's own libraries (the SITL bridge's
    # sockets and clock_gettime, GLIBC_2.17), which every manylinux2014 system has.
    assert "external shared libraries are required" not in text, text
    system = re.search(r"system-provided shared libraries: (.*?) This constrains", text)
    if system is None:
        assert "requires no external shared libraries" in text, text
    else:
        assert set(re.findall(r"(lib\w+\.so\.\d+) with versions", system[1])) <= {
            "libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2"}, system[1]


def test_unknown_wheel_platform_is_refused_by_name(sdist, tmp_path, tools):
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-index",
         "--no-build-isolation", "--no-cache-dir", "-C--build-option=--plat-name=musllinux_1_2",
         "-w", tmp_path, sdist], capture_output=True, text=True, env=user_env(tools))
    assert result.returncode != 0
    assert "--plat-name musllinux_1_2" in result.stdout + result.stderr
    assert not list(tmp_path.glob("*.whl"))


# ---- installed and run as a user does ---------------------------------------------------


def test_wheel_in_a_fresh_venv_runs_as_the_editable_install_does(
        wheels, tools, tmp_path, editable_session):
    bin_dir = fresh_venv(tmp_path / "venv")
    install(bin_dir, wheels[HOST], tools)
    env = user_env(bin_dir, tools)
    session = user_session(env, [str(bin_dir / "quadfmu")], tmp_path / "work")
    site = site_packages(bin_dir, env)
    assert_same_session(session, editable_session, site)
    # The FMU came from the wheel: nothing was built at run time.
    with zipfile.ZipFile(wheels[HOST]) as zf:
        packaged = zf.read(f"quadfmu/{fmu_module.ARTEFACTS}/Quadcopter.fmu")
    assert session["fmu_path"].read_bytes() == packaged
    # Every FMU the build makes is found by fmu-path, by name and FMI version.
    for entry in build_module().artefacts(HOST):
        if entry.kind == "fmu":
            found = run([bin_dir / "quadfmu", "fmu-path", "--name", entry.model, "--fmi",
                         entry.fmi_version[0]], env=env, cwd=tmp_path).stdout.strip()
            assert Path(found) == site / "quadfmu" / fmu_module.ARTEFACTS / entry.path
    # build --out copies them (and the SSP) out of the package; build alone says how.
    run([bin_dir / "quadfmu", "build", "--out", "fmus"], env=env, cwd=tmp_path)
    installed = site / "quadfmu" / fmu_module.ARTEFACTS
    umask = os.umask(0)
    os.umask(umask)
    for entry in build_module().artefacts(HOST):
        if entry.kind in ("fmu", "ssp"):
            copy = tmp_path / "fmus" / entry.path
            assert copy.read_bytes() == (installed / entry.path).read_bytes(), entry.path
            assert copy.stat().st_mode & 0o777 == 0o666 & ~umask  # a new file's mode
    refused = subprocess.run([bin_dir / "quadfmu", "build"], capture_output=True, text=True,
                             env=env, cwd=tmp_path)
    assert refused.returncode == 2 and "--out DIR" in refused.stderr


def test_fmu_path_of_an_fmu_that_is_not_there_lists_those_that_are(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run([sys.executable, "-m", "quadfmu", "fmu-path", "--name", "Quadrotor"],
                            capture_output=True, text=True, env=env, cwd=tmp_path)
    assert result.returncode == 2 and result.stdout == ""
    (line,) = result.stderr.splitlines()
    assert "no FMI 2.0 FMU of Quadrotor" in line and "Quadcopter (FMI 2.0, 3.0)" in line


def test_sdist_installs_with_no_compiler_and_runs_as_the_editable_install_does(
        builds, tools, tmp_path, editable_session):
    bin_dir = builds["sdist venv"]  # pip install quadfmu-0.1.0.tar.gz, no compiler on PATH
    env = user_env(bin_dir, tools)
    session = user_session(env, [str(bin_dir / "quadfmu")], tmp_path / "work")
    site = site_packages(bin_dir, env)
    assert_same_session(session, editable_session, site)


# ---- the Windows wheel under wine -------------------------------------------------------


def _member(wheel: Path, path: str, into: Path) -> Path:
    with zipfile.ZipFile(wheel) as zf:
        target = into / Path(path).name
        target.write_bytes(zf.read(f"quadfmu/{fmu_module.ARTEFACTS}/{path}"))
    return target


def _fmu_binary(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        (name,) = [n for n in zf.namelist() if n.startswith("binaries/")]
        target = into / Path(name).name
        target.write_bytes(zf.read(name))
    return target


def _batch_input(path: Path) -> dict:
    """Twelve vehicles of Table 1's four cases, both formulations and three masses, 2 s at
    10 ms, written as batch_harness.c reads them; returns what run_batch takes for the same."""
    from quadfmu import batch
    from quadfmu.model import paper

    rpm = np.array([paper.CASES[1 + k % 4] for k in range(12)], dtype=float)
    m = np.repeat([0.95, 1.0, 1.05], 4)
    formulation = np.array([1 + (k // 2) % 2 for k in range(12)], dtype=np.int32)
    base = batch.parameter_defaults("paper")
    params = np.array([[m[k] if name == "m" else base[name] for name in batch.PARAMETER_NAMES]
                       for k in range(12)])
    initial = np.zeros((12, len(batch.INITIAL_NAMES)))
    inputs = np.zeros((12, 1, batch.N_INPUTS))
    inputs[:, 0, :4] = rpm
    limits = np.array([np.inf, -np.inf, -np.inf, -np.inf, np.inf, np.inf, np.inf])
    n_steps, step, internal_step = 200, 0.01, 1e-3
    with path.open("wb") as f:
        np.array([12, 1, n_steps, 1], dtype="<i8").tofile(f)
        np.array([step, internal_step], dtype="<f8").tofile(f)
        for array, dtype in ((params, "<f8"), (formulation, "<i4"), (initial, "<f8"),
                             (inputs, "<f8"), (limits, "<f8")):
            np.ascontiguousarray(array, dtype=dtype).tofile(f)
    return {"rpm": rpm, "params": {"m": m}, "formulation": formulation, "stop_time": 2.0,
            "step": step, "internal_step": internal_step}


def _batch_output(data: bytes, n_outputs: int) -> dict[int, np.ndarray]:
    """ISA index -> final outputs (12, n_outputs), from batch_harness.c's OUTPUT."""
    out, at = {}, 0
    record = np.dtype([("step", "<i8"), ("reason", "<i4")])
    while at < len(data):
        (isa,) = np.frombuffer(data, "<i4", 1, at)
        at += 4
        out[int(isa)] = np.frombuffer(data, "<f8", 12 * n_outputs, at).reshape(12, n_outputs)
        at += 8 * 12 * n_outputs
        stops = np.frombuffer(data, record, 12, at)
        at += record.itemsize * 12
        assert np.all(stops["step"] == -1) and np.all(stops["reason"] == 0)
    return out


def test_windows_wheel_fmu_and_batch_library_under_wine_equal_linux_bit_for_bit(
        wheels, tmp_path):
    from quadfmu import batch

    wine = wine_command()
    require(wine is not None, "wine", "apt-get install wine64")
    win, linux = tmp_path / "win", tmp_path / "linux"
    win.mkdir()
    linux.mkdir()
    env = wine_env()

    # The FMU: tests/c/fmu_harness.c's full life cycle, its outputs printed exactly (%.17g).
    win_fmu = _member(wheels["win_amd64"], "Quadcopter.fmu", win)
    linux_fmu = _member(wheels[HOST], "Quadcopter.fmu", linux)
    on_windows, on_linux = life_cycle_on_windows_and_linux(
        (_fmu_binary(win_fmu, win), win_fmu), (_fmu_binary(linux_fmu, linux), linux_fmu),
        tmp_path)
    # The same code on the UCRT's (wine's) libm and on glibc's: seen identical, as today's
    # win64 DLL is; bit for bit is the claim.
    assert on_windows == on_linux != {}

    # The batch library: the same vehicles through batch_harness.c, each lane integrator.
    inputs = tmp_path / "batch.in"
    options = _batch_input(inputs)
    windows_executable(["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1",
                        BATCH_HARNESS], win / "batch_harness.exe")
    run(["cc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1", BATCH_HARNESS,
         "-o", linux / "batch_harness", "-ldl"])
    win_lib = _member(wheels["win_amd64"], "libquadbatch.dll", win)
    linux_lib = _member(wheels[HOST], "libquadbatch.so", linux)
    run([*wine, win / "batch_harness.exe", win_lib, inputs, win / "batch.out"], env=env)
    run([linux / "batch_harness", linux_lib, inputs, linux / "batch.out"])
    on_windows = _batch_output((win / "batch.out").read_bytes(), len(batch.OUTPUT_NAMES))
    on_linux = _batch_output((linux / "batch.out").read_bytes(), len(batch.OUTPUT_NAMES))
    assert on_windows.keys() == on_linux.keys() and len(on_linux) >= 2  # scalar and lanes
    for isa, final in on_windows.items():
        # Every output, the Euler angles included: their atan2 is quad_math.h's, not the C
        # runtime's (wine's UCRT and glibc differ in the last bit of 18% of atan2).
        np.testing.assert_array_equal(final.view("<u8"), on_linux[isa].view("<u8"),
                                      err_msg=f"isa {isa}")
    # And the harness flies what quadfmu.batch flies, with the Linux wheel's library.
    direct = batch.run_batch(library=linux_lib, record_every=0, **options)
    for isa, final in on_linux.items():
        np.testing.assert_array_equal(final, direct.final, err_msg=f"isa {isa}")
