"""Shared fixtures: the FMUs built from the current sources once for the whole run.

Under pytest-xdist every worker is a session of its own; the builds are deterministic, so the
first worker to need one builds it under a file lock in the run's shared temp dir and the
others wait for it and use the same file (one build per run, not one per worker)."""

from __future__ import annotations

import fcntl
import importlib.util
import os
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest

from quadfmu.fmu import ensure_fmu, ensure_fmu3
from quadfmu_build.build_cache import ENV as BUILD_CACHE_ENV
from quadfmu_build.build_cache import prune
from quadfmu_build.paths import user_cache

WINDOWS_RUNTIME = pytest.StashKey["subprocess.Popen | None"]()  # its background build


def _run_dir(config: pytest.Config) -> Path:
    """The temp dir the whole run shares: an xdist worker's base temp is <run>/popen-gwN.
    (A worker is told by its workerinput, not by the environment, which a pytest run in a
    test's subprocess inherits.)"""
    base = config._tmp_path_factory.getbasetemp()
    return base.parent if hasattr(config, "workerinput") else base


@contextmanager
def _run_lock(config: pytest.Config, name: str):
    """An exclusive lock, `name`, over every worker of this run (released if a worker dies)."""
    with open(_run_dir(config) / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def pytest_configure(config):
    _ctrl_c_reaches_commands()
    _bytecode_written()


def _ctrl_c_reaches_commands() -> None:
    """Ctrl-C reaches the commands the tests stop with SIGINT (quadfmu sitl, a sweep, a rerun
    stream) even when pytest itself was started with SIGINT ignored, as a shell does for a
    job sent to the background (`cmd &`): an ignored signal stays ignored across exec, and
    Python then installs no KeyboardInterrupt. A handler of our own resets to the default at
    exec, so the xdist workers and every command a test starts get Python's usual one."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _bytecode_written() -> None:
    """Bytecode is written, as Python does by default, even where PYTHONDONTWRITEBYTECODE
    (set by many container images, CI's among them) asks for none: else each worker and
    each Python a test starts compiles the package again, and pytest rewrites every test
    module again (a worker's collection 12 s, not 5). Done before xdist starts the workers,
    which inherit it; git ignores __pycache__/."""
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    sys.dont_write_bytecode = False


def _start_windows_runtime(folder: Path) -> subprocess.Popen | None:
    """zig builds its C runtime for Windows (mingw-w64) the first time it links for Windows
    on a machine (or from a new zig install): some 150 s of one core, which the Windows
    builds and wine tests otherwise wait out, a core idle beside them. Started in the
    background as the run begins, by the FMUs' own link command, it overlaps tests that need
    no zig; the first Windows build then waits on zig's lock only for what is left. With the
    runtime built it is a one-second link."""
    if importlib.util.find_spec("ziglang") is None:
        return None
    from quadfmu_build.compilers import zig_environment, zig_library_command

    (folder / "windows_runtime.c").write_text("int windows_runtime(void) { return 0; }\n")
    cmd = zig_library_command("x86_64-windows-gnu", folder, ["windows_runtime.c"],
                              folder / "windows_runtime.dll", [])
    return subprocess.Popen(cmd, cwd=folder, env=zig_environment(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def pytest_sessionstart(session):
    """Build the FMUs (FMI 2.0 and 3.0) and the batch library once, before any test, so that
    no test (a CLI run in a subprocess, say) sees a build happen in the middle of it. The
    xdist controller gets here before it starts the workers, which then find them fresh."""
    from quadfmu.batch import ensure_library

    if not hasattr(session.config, "workerinput"):
        # One compile of each library (quadfmu_build.build_cache): the wheels, the platform
        # builds and the tests' own builds share them, and so does the next run, which then
        # compiles only what changed. The workers and the commands the tests start inherit
        # it; the tests of reproducibility turn it off, and QUADFMU_BUILD_CACHE= (empty)
        # compiles everything.
        os.environ.setdefault(BUILD_CACHE_ENV, str(user_cache("quadfmu-build")))
        if os.environ[BUILD_CACHE_ENV]:
            prune(Path(os.environ[BUILD_CACHE_ENV]))
        session.config.stash[WINDOWS_RUNTIME] = _start_windows_runtime(_run_dir(session.config))
        # One wine prefix for the run's wine tests (harness.wine_env makes it on first use).
        os.environ["WINEPREFIX"] = str(_run_dir(session.config) / "wine")
    with _run_lock(session.config, "dist"):
        ensure_fmu()
        ensure_fmu3()
        ensure_library()


def pytest_sessionfinish(session):
    """A run that ends before zig's Windows runtime is built stops the build, rather than
    leave it running after pytest; and the run's wine server stops with the run."""
    warming = session.config.stash.get(WINDOWS_RUNTIME, None)
    if warming is not None and warming.poll() is None:
        warming.kill()
        warming.wait()
    if not hasattr(session.config, "workerinput"):
        from harness import stop_wine_server

        stop_wine_server(_run_dir(session.config) / "wine")


@pytest.fixture(scope="session")
def built_once(pytestconfig):
    """built_once(name, make): the directory `make(directory)` filled, once per run whichever
    worker asks first (the others wait on the lock and reuse it)."""

    def get(name, make):
        where = _run_dir(pytestconfig) / "built" / name
        with _run_lock(pytestconfig, f"built-{name}"):
            if not (where / ".done").exists():
                where.mkdir(parents=True, exist_ok=True)
                make(where)
                (where / ".done").touch()
        return where

    return get


# fixture -> (model, its table's name in quadfmu_build, FMI version): each built the same way.
BUILT_FMUS = {
    "controller_fmu_path": ("QuadController", "CONTROLLER_TOML", "2.0"),
    "controller_fmu3_path": ("QuadController", "CONTROLLER_TOML", "3.0"),
    "closed_loop_fmu_path": ("QuadClosedLoop", "CLOSED_LOOP_TOML", "2.0"),
    "estimator_fmu_path": ("QuadEstimator", "ESTIMATOR_TOML", "2.0"),
    "estimator_fmu3_path": ("QuadEstimator", "ESTIMATOR_TOML", "3.0"),
    "sensors_fmu_path": ("QuadSensors", "SENSORS_TOML", "2.0"),
    "sensors_fmu3_path": ("QuadSensors", "SENSORS_TOML", "3.0"),
}


def _built_fmu_fixture(name, model, table, fmi_version):
    def fixture(built_once):
        import quadfmu_build

        def make(where):
            quadfmu_build.build(where / f"{model}.fmu", model_toml=getattr(quadfmu_build, table),
                            fmi_version=fmi_version)

        return built_once(f"{model}-{fmi_version}", make) / f"{model}.fmu"

    fixture.__doc__ = (f"{model}.fmu (FMI {fmi_version}) built from the current sources, "
                       "once per run.")
    return pytest.fixture(scope="session", name=name)(fixture)


for name, spec in BUILT_FMUS.items():
    globals()[name] = _built_fmu_fixture(name, *spec)


@pytest.fixture(scope="session")
def fmu_path():
    """dist/Quadcopter.fmu, rebuilt first if it is missing or older than its sources."""
    return ensure_fmu()


@pytest.fixture(scope="session")
def fmu3_path():
    """dist/fmi3/Quadcopter.fmu, the FMI 3.0 FMU, rebuilt first if it is missing or stale."""
    return ensure_fmu3()


@pytest.fixture(scope="session")
def sanitized_fmu_path(built_once):
    """Quadcopter.fmu (FMI 2.0) with the core and the glue built with ASan and UBSan (any
    report aborts), once per run: the fuzzer and the memory tests both run it."""
    from harness import SANITIZERS

    from quadfmu import fmu as fmu_module

    def make(where):
        fmu_module.build(where / "Quadcopter.fmu", extra_cflags=SANITIZERS)

    return built_once("Quadcopter-2.0-sanitized", make) / "Quadcopter.fmu"


@pytest.fixture(scope="session")
def hover_ssp_path(tmp_path_factory, fmu_path, controller_fmu_path):
    """QuadHover.ssp around the two FMUs, with X_ref = 1 m added to the take-off to 1 m."""
    from quadfmu.fmu import system

    out = tmp_path_factory.mktemp("ssp") / "QuadHover.ssp"
    params = {system.QUAD: {"formulation": 2}, system.CONTROLLER: {"X_ref": 1.0, "Z_ref": 1.0}}
    return system.write_hover_ssp(out, quadcopter_fmu=fmu_path,
                                  controller_fmu=controller_fmu_path, parameters=params)


@pytest.fixture
def no_build_cache(monkeypatch):
    """Every library compiled here, none copied from the run's build cache: for the tests
    that two compiles give the same bytes."""
    monkeypatch.delenv(BUILD_CACHE_ENV, raising=False)


@pytest.fixture(scope="session")
def sweep_of_50(built_once):
    """A sweep of 50 case-2 flights over 3 s with their trajectories kept (every 5th point),
    the initial yaw psi0 drawn from [-0.6, 0.6] rad: case 2 rolls toward -Y_B, so the paths
    fan out. Shared by the viewer's browser and rerun tests (run once per run: the draws are
    seeded, so every worker would make the same)."""
    from quadfmu.sweep import SweepSpec, run_sweep

    def make(where):
        spec = SweepSpec(vary=["psi0=-0.6:0.6"], samples=50, cases=[2], stop_time=3.0,
                         trajectories=True, trajectory_every=5)
        run_sweep(spec, out=where / "yaw", progress=False)

    return built_once("sweep_of_50", make) / "yaw"


# ---- how the tests are spread over the xdist workers (--dist loadgroup) -----------------

# Modules whose tests are slow one by one and share no costly module fixture: their tests
# are spread over the workers singly instead of running as one group.
SPREAD = {"test_fmu_fuzz", "test_mutants"}
# Modules that must not run beside each other: the real ArduPilot flights (fixed ports, and
# a speed they assert only with a core to spare, see their load check) and the headless
# browser (wall-clock pacing of the playback). One worker runs them one after the other.
ALONE = {"test_sitl_ardupilot": "alone", "test_viewer_browser": "alone"}
# The groups that take longest, started first so that no worker is left with a long one at
# the end (from `pytest --durations`); the rest follow in collection order.
LONGEST_FIRST = ["test_wheels", "alone", "test_fmu_platforms", "test_fmi3_platforms",
                 "test_fmu_robustness", "test_paper_report"]


def _group(item) -> str | None:
    """The xdist group of a test: its own mark, else ALONE's, else its module's (so module
    fixtures are set up once, as without xdist), none for a module in SPREAD."""
    marks = [m.args[0] if m.args else m.kwargs.get("name") for m in
             item.iter_markers("xdist_group")]
    if marks:
        return marks[0]
    stem = item.path.stem
    return ALONE.get(stem, None if stem in SPREAD else stem)


def pytest_collection_modifyitems(config, items):
    for item in items:
        group = _group(item)
        if group is not None and not any(item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group(group))
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(_group(item), len(rank)))
